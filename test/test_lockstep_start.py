"""Lockstep starts on a connected graph, and its stepping is measured.

The generator subscribes /clock only once its samples reach the controller, so the plant
never steps into a graph still being discovered: a sample published to a writer that has
not matched its reader comes by the late-joiner path, up to 3 s later (Fast DDS's
participant announcement period; bench/README.md, "Lockstep's slow mode"). Also here:
the per-step trace (UNICYCLE_TRACKING_STEP_TRACE) and run's steps/s with its first and
last quarter.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from unicycle_tracking.ros import steptrace


def test_a_trace_keeps_its_rows_in_order_and_stops_at_its_capacity(tmp_path: Path) -> None:
    trace = steptrace.StepTrace(tmp_path / 'node-12.npy', capacity=3)
    for k in range(5):
        trace.add(steptrace.SEND, k * 10_000_000)
    trace.write()
    rows = steptrace.load(tmp_path)['node']
    assert rows['stamp_ns'].tolist() == [0, 10_000_000, 20_000_000]  # the first 3 of 5
    assert (rows['event'] == steptrace.SEND).all()
    assert (np.diff(rows['t_ns']) >= 0).all()


def test_trace_is_a_no_op_unless_started(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(steptrace, '_trace', None)
    monkeypatch.delenv(steptrace.ENV, raising=False)
    steptrace.start('node')
    steptrace.trace(steptrace.SEND, 0)
    assert steptrace._trace is None


def test_stepping_summary_shows_a_slow_first_quarter() -> None:
    pytest.importorskip('rclpy')
    from unicycle_tracking.run.watch import stepping_summary

    # 101 steps: the first 40 gaps of 10 ms (100 steps/s), the last 60 of 1 ms (1000/s).
    gaps = [0.010] * 40 + [0.001] * 60
    times = np.concatenate([[0.0], np.cumsum(gaps)]).tolist()
    stamps = [k * 10_000_000 for k in range(101)]
    text = stepping_summary(stamps, times)
    # A quarter is 25 steps: the first 25 gaps take 0.25 s, the last 25 take 0.025 s; the
    # whole: 100 gaps in 0.46 s = 217 steps/s.
    assert text == ('101 steps in 0.46 s of stepping (217 steps/s; first quarter 100, '
                    'last quarter 1000)'), text
    assert stepping_summary(stamps[:3], times[:3]) == '3 steps'


@pytest.mark.ros
def test_the_generator_subscribes_clock_only_once_its_samples_reach_the_controller() -> None:
    pytest.importorskip('rclpy')
    from geometry_msgs.msg import AccelStamped
    from nav_msgs.msg import Odometry
    from rclpy.node import Node

    from helpers.ros import scenario_args
    from unicycle_tracking.nodes.reference_generator import ReferenceGenerator
    from unicycle_tracking.ros.runner import NodeStack, private_context

    def clock_readers(node: Node) -> set[str]:
        return {i.node_name for i in node.get_subscriptions_info_by_topic('/clock')}

    args = scenario_args('straight_test1', 'duration:=1.0')
    with private_context() as ctx:
        generator = ReferenceGenerator(context=ctx, cli_args=args)
        # A reader of another name: matched, but not the controller the samples are for.
        other = Node('plotter', context=ctx)
        other.create_subscription(Odometry, 'reference', lambda m: None, 10)
        stack = NodeStack(ctx, [generator, other])
        try:
            assert stack.spin_until(lambda: generator.reference_pub.get_subscription_count()
                                    == 1, 10.0)
            stack.spin_for(0.3)
            assert 'reference_generator' not in clock_readers(other)
            # The controller's name, reference only: accel is not read by anyone yet, so it
            # is connected too (every reader the graph shows is matched: none).
            controller = Node('tracking_controller', context=ctx)
            controller.create_subscription(Odometry, 'reference', lambda m: None, 10)
            controller.create_subscription(AccelStamped, 'reference/accel', lambda m: None, 10)
            stack.add(controller)
            assert stack.spin_until(lambda: 'reference_generator' in clock_readers(other),
                                    10.0)
            assert generator.reference_pub.get_subscription_count() == 2
            assert generator.accel_pub.get_subscription_count() == 1
        finally:
            stack.close()


@pytest.mark.ros
def test_without_its_controller_the_generator_answers_after_the_grace_and_warns(
        monkeypatch: pytest.MonkeyPatch) -> None:
    pytest.importorskip('rclpy')
    from nav_msgs.msg import Odometry
    from rclpy.node import Node

    from helpers.ros import scenario_args
    from unicycle_tracking.nodes import reference_generator as module
    from unicycle_tracking.ros.runner import NodeStack, private_context

    monkeypatch.setattr(module, 'CONNECT_GRACE', 0.5)
    args = scenario_args('straight_test1', 'duration:=1.0', 'start_with:=/my_controller')
    with private_context() as ctx:
        generator = module.ReferenceGenerator(context=ctx, cli_args=args)
        warnings: list[str] = []
        monkeypatch.setattr(generator.get_logger(), 'warning',
                            lambda text, **kw: warnings.append(text))
        reader = Node('tracking_controller', context=ctx)  # the default name, not start_with's
        reader.create_subscription(Odometry, 'reference', lambda m: None, 10)
        stack = NodeStack(ctx, [generator, reader])
        try:
            assert stack.spin_until(lambda: any(
                i.node_name == 'reference_generator'
                for i in reader.get_subscriptions_info_by_topic('/clock')), 10.0)
            assert warnings == ['/my_controller (start_with) has not subscribed reference '
                                'after 0.5 s: answering /clock for the readers there are']
        finally:
            stack.close()


def test_the_shipped_fastdds_profile_only_shortens_the_announcement_period() -> None:
    import xml.etree.ElementTree as ET

    from unicycle_tracking.core.params.scenario import config_dirs

    path = config_dirs()[0] / 'fastdds.xml'
    root = ET.parse(path).getroot()
    ns = {'d': 'http://www.eprosima.com'}
    # One participant profile, the default, with one setting: an announcement every 0.25 s
    # (Fast DDS: 3 s); no transport, QoS or discovery range of its own.
    (participant,) = root.findall('d:profiles/*', ns)
    assert participant.tag.endswith('participant')
    assert participant.get('is_default_profile') == 'true'
    period = participant.find('d:rtps/d:builtin/d:discovery_config/d:leaseAnnouncement', ns)
    assert period is not None
    assert (period.findtext('d:sec', namespaces=ns),
            period.findtext('d:nanosec', namespaces=ns)) == ('0', '250000000')
    assert len(list(participant.iter())) == 7  # participant, rtps, builtin, config, period, 2
