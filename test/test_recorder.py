"""The recorder node: every published message lands in a valid bag, and SIGTERM closes it."""

from __future__ import annotations

from collections.abc import Callable, Iterator
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any

from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import TwistStamped
from nav_msgs.msg import Odometry
import pytest
from rclpy.clock import Clock, ClockType
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosbags.highlevel import AnyReader
from rosgraph_msgs.msg import Clock as ClockMsg

from unicycle_tracking.bag import BagExistsError, read_counts, read_metadata
from unicycle_tracking.nodes.recorder import Recorder, RecorderError
from unicycle_tracking.ros.runner import private_context
from unicycle_tracking.ros.runner import spin_until as run_spin_until

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
RATE_HZ = 1000
DURATION_S = 10.0
# Most messages per topic the talker may run ahead of the recorder (< its history depth).
BACKLOG = 500


def stamp(i: int) -> Time:
    return Time(sec=i // 1000, nanosec=(i % 1000) * 1_000_000)


def make_odom(i: int) -> Odometry:
    msg = Odometry()
    msg.header.stamp = stamp(i)
    msg.header.frame_id = 'odom'
    msg.pose.pose.position.x = float(i)
    return msg


def make_twist(i: int) -> TwistStamped:
    msg = TwistStamped()
    msg.header.stamp = stamp(i)
    msg.twist.linear.x = float(i)
    return msg


def make_diagnostics(i: int) -> DiagnosticArray:
    msg = DiagnosticArray()
    msg.header.stamp = stamp(i)
    msg.status = [DiagnosticStatus(name='tracking', message=str(i))]
    return msg


def make_clock(i: int) -> ClockMsg:
    return ClockMsg(clock=stamp(i))


# name -> (class, factory, how to read the index back from the deserialised message)
STREAMS: dict[str, tuple[Any, Callable[[int], Any], Callable[[Any], int]]] = {
    'odom': (Odometry, make_odom, lambda m: int(m.pose.pose.position.x)),
    'cmd_vel': (TwistStamped, make_twist, lambda m: int(m.twist.linear.x)),
    '/diagnostics': (DiagnosticArray, make_diagnostics, lambda m: int(m.status[0].message)),
    '/clock': (ClockMsg, make_clock, lambda m: m.clock.sec * 1000 + m.clock.nanosec // 10**6),
}


@pytest.fixture
def context() -> Iterator[Context]:
    with private_context() as ctx:  # the test process's leased domain (conftest.py)
        yield ctx


def spin_until(executor: Any, done: Callable[[], bool], timeout: float) -> bool:
    return run_spin_until(executor, (), done, timeout=timeout)


def recorder(context: Context, bag: Path, topics: list[str], **extra: Any) -> Recorder:
    overrides = [Parameter('topics', value=topics), Parameter('bag_path', value=str(bag)),
                 *(Parameter(k, value=v) for k, v in extra.items())]
    return Recorder(context=context, parameter_overrides=overrides)


def test_records_every_message_of_four_topics_at_1khz(context: Context, tmp_path: Path) -> None:
    bag = tmp_path / 'run'
    talker = Node('talker', context=context)
    qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
    publishers = {name: talker.create_publisher(cls, name, qos)
                  for name, (cls, _, _) in STREAMS.items()}
    rec = recorder(context, bag, list(STREAMS), flush_interval=0.1)
    executor = EventsExecutor(context=context)
    executor.add_node(talker)
    executor.add_node(rec)
    try:
        assert spin_until(executor, lambda: not rec.pending_topics and all(
            p.get_subscription_count() >= 1 for p in publishers.values()), 10.0), \
            rec.pending_topics
        sent = dict.fromkeys(STREAMS, 0)
        start = time.monotonic()
        wall_start = time.time_ns()

        resolved = {name: rec.resolve_topic_name(name) for name in STREAMS}
        total = int(DURATION_S * RATE_HZ)

        def publish_due() -> None:
            # Catch up on what is due, so a stalled VM changes the burst size, not the rate;
            # but never run more than BACKLOG ahead of what the recorder has taken: the
            # publisher's own keep-last history (depth 1000) would otherwise overwrite
            # unacknowledged messages on a machine too loaded to keep up, and the test would
            # measure its own publisher instead of the recorder.
            due = int(min(time.monotonic() - start, DURATION_S) * RATE_HZ)
            for name, publisher in publishers.items():
                make = STREAMS[name][1]
                limit = min(due, rec.counts.get(resolved[name], 0) + BACKLOG)
                while sent[name] < limit:
                    publisher.publish(make(sent[name]))
                    sent[name] += 1

        talker.create_timer(0.005, publish_due, clock=Clock(clock_type=ClockType.STEADY_TIME))
        assert spin_until(executor, lambda: all(
            rec.counts.get(resolved[n], 0) >= total for n in STREAMS), DURATION_S + 60.0), \
            (rec.counts, sent)
        wall_end = time.time_ns()
    finally:
        rec.destroy_node()  # closes the bag
        talker.destroy_node()
    expected = {resolved[name]: count for name, count in sent.items()}
    assert all(count == total for count in sent.values()), sent
    assert rec.counts == expected
    assert read_counts(bag) == expected
    info = read_metadata(bag)
    assert info['message_count'] == sum(expected.values())
    for entry in info['topics_with_message_count']:
        (offered,) = entry['topic_metadata']['offered_qos_profiles']
        assert offered['reliability'] == 'reliable' and offered['durability'] == 'volatile'
        assert entry['topic_metadata']['type_description_hash'].startswith('RIHS01_')
    names = {resolved[name]: name for name in STREAMS}
    seen = dict.fromkeys(STREAMS, 0)
    with AnyReader([bag]) as reader:
        for connection, timestamp, raw in reader.messages():
            name = names[connection.topic]
            index = STREAMS[name][2](reader.deserialize(raw, connection.msgtype))
            assert index == seen[name], f'{name}: got {index}, expected {seen[name]}'
            seen[name] += 1
            assert wall_start <= timestamp <= wall_end
    assert seen == sent


def test_record_all_subscribes_to_topics_that_appear_later(context: Context,
                                                          tmp_path: Path) -> None:
    rec = recorder(context, tmp_path / 'all', ['all'])
    talker = Node('late_talker', context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(rec)
    executor.add_node(talker)
    try:
        spin_until(executor, lambda: False, 0.3)
        late = talker.create_publisher(TwistStamped, 'late/cmd', 10)
        hidden = talker.create_publisher(TwistStamped, '_hidden', 10)
        assert spin_until(executor, lambda: '/late/cmd' in rec.subscribed_topics
                          and late.get_subscription_count() >= 1, 10.0)
        for i in range(20):
            late.publish(make_twist(i))
            hidden.publish(make_twist(i))
        assert spin_until(executor, lambda: rec.counts.get('/late/cmd') == 20, 10.0)
        assert '/_hidden' not in rec.subscribed_topics and rec.pending_topics == []
    finally:
        rec.destroy_node()
        talker.destroy_node()
    assert read_counts(tmp_path / 'all')['/late/cmd'] == 20


def test_stamps_are_sim_time_when_use_sim_time(context: Context, tmp_path: Path) -> None:
    rec = recorder(context, tmp_path / 'sim', ['/clock', 'odom'], use_sim_time=True)
    talker = Node('sim_talker', context=context)
    clock = talker.create_publisher(ClockMsg, '/clock', 10)
    odom = talker.create_publisher(Odometry, 'odom', 10)
    executor = EventsExecutor(context=context)
    executor.add_node(rec)
    executor.add_node(talker)
    sim_ns = 1_234 * 10**9 + 5_000_000
    try:
        assert spin_until(executor, lambda: not rec.pending_topics
                          and odom.get_subscription_count() >= 1, 10.0)
        clock.publish(ClockMsg(clock=Time(sec=1_234, nanosec=5_000_000)))
        assert spin_until(executor,
                          lambda: rec.get_clock().now().nanoseconds == sim_ns, 10.0)
        odom.publish(make_odom(7))
        assert spin_until(executor, lambda: rec.counts.get('/odom') == 1, 10.0)
    finally:
        rec.destroy_node()
        talker.destroy_node()
    with AnyReader([tmp_path / 'sim']) as reader:
        stamps = {c.topic: t for c, t, _ in reader.messages()}
    assert stamps['/odom'] == sim_ns


def test_bad_parameters_are_refused(context: Context, tmp_path: Path) -> None:
    with pytest.raises(RecorderError, match='bag_path is required'):
        Recorder(context=context)
    with pytest.raises(RecorderError, match="use \\['all'\\] alone"):
        recorder(context, tmp_path / 'x', ['all', 'odom'])
    with pytest.raises(RecorderError, match='invalid topic name'):
        recorder(context, tmp_path / 'x', ['bad name!'])
    (tmp_path / 'used').mkdir()
    (tmp_path / 'used' / 'file').write_text('x')
    with pytest.raises(BagExistsError, match='not empty'):
        recorder(context, tmp_path / 'used', ['odom'])
    assert not (tmp_path / 'x').exists()


def test_main_closes_the_bag_on_sigterm(context: Context, tmp_path: Path) -> None:
    bag = tmp_path / 'sigterm'
    domain = context.get_domain_id()
    env = {**os.environ, 'ROS_DOMAIN_ID': str(domain),
           'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST',
           'PYTHONPATH': str(ROOT) + os.pathsep + os.environ.get('PYTHONPATH', '')}
    code = 'import sys; from unicycle_tracking.nodes.recorder import main; sys.exit(main())'
    name = f'recorder_sigterm_{os.getpid()}'
    err = tmp_path / 'recorder.err'
    with err.open('w') as stderr:
        child = subprocess.Popen(
            [sys.executable, '-c', code, '--ros-args', '-r', f'__node:={name}',
             '-p', f'bag_path:={bag}', '-p', 'flush_interval:=0.1'],
            stdout=subprocess.DEVNULL, stderr=stderr, env=env)
    talker = Node('diagnostics_talker', context=context)
    publisher = talker.create_publisher(DiagnosticArray, '/diagnostics', 100)
    executor = EventsExecutor(context=context)
    executor.add_node(talker)

    def child_listens() -> bool:
        # This child's own subscription: a recorder of an earlier run in this domain can
        # linger in discovery for seconds after it was killed, and match the publisher.
        infos = talker.get_subscriptions_info_by_topic('/diagnostics')
        return any(info.node_name == name for info in infos) \
            and publisher.get_subscription_count() >= 1

    try:
        assert spin_until(executor, lambda: child_listens() or child.poll() is not None,
                          20.0), err.read_text()
        assert child.poll() is None, err.read_text()
        for i in range(50):
            publisher.publish(make_diagnostics(i))
            spin_until(executor, lambda: False, 0.01)
        spin_until(executor, lambda: False, 0.5)
        child.send_signal(signal.SIGTERM)
        status = child.wait(timeout=15.0)
    finally:
        if child.poll() is None:
            child.kill()
            child.wait()
        talker.destroy_node()
    log = err.read_text()
    assert status == 0, log
    assert 'recorded' in log and str(bag) in log, log
    counts = read_counts(bag)  # a summary exists: the bag was closed, not cut off
    assert 1 <= counts['/diagnostics'] <= 50
    assert read_metadata(bag)['message_count'] == sum(counts.values())
