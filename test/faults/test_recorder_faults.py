"""Fault suite: the recorder loses nothing while its executor is stalled.

While the recorder's executor is busy (a stall of its process, a flush, or, here, a
publisher that holds its thread), arriving messages wait in the subscription's keep-last
queue; a queue that fills drops its oldest message. The recorder's queues hold 5000 (the
most Fast DDS keeps without a resource-limits profile), so a burst of 4000 messages per
topic that the recorder cannot take until it is over must all land in the bag.
"""

from __future__ import annotations

from pathlib import Path
import threading
from typing import Any

import pytest

pytest.importorskip('rclpy')

from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosbags.highlevel import AnyReader  # noqa: E402

from unicycle_tracking.bag import read_counts  # noqa: E402
from unicycle_tracking.nodes.recorder import QOS_DEPTH, Recorder  # noqa: E402
from unicycle_tracking.ros.runner import private_context, spin_until  # noqa: E402

from test_recorder import STREAMS  # noqa: E402

pytestmark = pytest.mark.ros

BURST = 4000


def test_a_burst_deeper_than_before_lands_whole_while_the_recorder_cannot_take(
        tmp_path: Path) -> None:
    assert BURST < QOS_DEPTH
    bag = tmp_path / 'burst'
    with private_context() as ctx:
        talker = Node('burst_talker', context=ctx)
        qos = QoSProfile(depth=BURST, reliability=ReliabilityPolicy.RELIABLE)
        publishers = {name: talker.create_publisher(cls, name, qos)
                      for name, (cls, _, _) in STREAMS.items()}
        rec = Recorder(context=ctx, parameter_overrides=[
            Parameter('topics', value=list(STREAMS)), Parameter('bag_path', value=str(bag))])
        executor = EventsExecutor(context=ctx)
        executor.add_node(talker)
        executor.add_node(rec)
        fired: list[int] = []

        def burst() -> None:
            # Runs on the executor's thread: the recorder takes nothing until it returns.
            if fired:
                return
            fired.append(threading.get_ident())
            for name, publisher in publishers.items():
                make = STREAMS[name][1]
                for i in range(BURST):
                    publisher.publish(make(i))

        try:
            assert spin_until(executor, (), lambda: not rec.pending_topics and all(
                p.get_subscription_count() >= 1 for p in publishers.values()), timeout=10.0)
            talker.create_timer(0.01, burst, clock=Clock(clock_type=ClockType.STEADY_TIME))
            resolved = {name: rec.resolve_topic_name(name) for name in STREAMS}
            assert spin_until(executor, (), lambda: bool(fired) and all(
                rec.counts.get(resolved[n], 0) >= BURST for n in STREAMS), timeout=120.0), \
                rec.counts
            assert fired == [threading.get_ident()]  # the burst held the recorder's thread
        finally:
            rec.destroy_node()
            talker.destroy_node()
    expected = {resolved[name]: BURST for name in STREAMS}
    assert read_counts(bag) == expected
    names = {resolved[name]: name for name in STREAMS}
    seen: dict[str, int] = dict.fromkeys(STREAMS, 0)
    msg: Any
    with AnyReader([bag]) as reader:
        for connection, _, raw in reader.messages():
            name = names[connection.topic]
            msg = reader.deserialize(raw, connection.msgtype)
            assert STREAMS[name][2](msg) == seen[name]  # in order, none missing
            seen[name] += 1
    assert seen == dict.fromkeys(STREAMS, BURST)
