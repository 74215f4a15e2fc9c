"""A trajectory delivered twice is one goal: the generator answers the copy again.

A volatile reader that matches a writer late never gets what the writer published before
(eProsima/Fast-DDS#2641), so `send` publishes again when no answer comes. The generator
must then take a copy (the same bytes, within DUPLICATE_WINDOW of the last one) as a
re-delivery: no new goal, and its answer once more for the sender that missed it.
"""

from __future__ import annotations

from typing import Any

import pytest

pytest.importorskip('rclpy')

from diagnostic_msgs.msg import DiagnosticStatus  # noqa: E402
from rclpy.serialization import serialize_message  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from helpers.ros import scenario_args  # noqa: E402
from unicycle_tracking.core.trajectory.goals import goal_key  # noqa: E402
from unicycle_tracking.nodes import reference_generator as module  # noqa: E402
from unicycle_tracking.ros.qos import LATCHED_QOS  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402

pytestmark = pytest.mark.ros


def values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def test_the_same_bytes_again_are_answered_again_and_start_no_goal(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(module, 'DUPLICATE_WINDOW', 1.0)
    args = scenario_args('straight_test1', 'trajectory.initial:=none')
    stop = MultiDOFJointTrajectory()  # empty: the reference ends now (succeeds at once)
    stop.header.frame_id = 'odom'
    data = serialize_message(stop)
    with private_context() as ctx:
        generator = module.ReferenceGenerator(context=ctx, cli_args=args)
        statuses: list[Any] = []
        generator.create_subscription(DiagnosticStatus, 'reference_trajectory/status',
                                      statuses.append, LATCHED_QOS)
        stack = NodeStack(ctx, [generator])
        try:
            def answers() -> list[dict[str, str]]:
                return [values(s) for s in statuses if s.message.startswith('accepted')]

            generator._on_multidof(data)
            assert stack.spin_until(lambda: len(answers()) == 1, 10.0), statuses
            generator._on_multidof(data)  # a copy, 0 s later: answered again
            assert stack.spin_until(lambda: len(answers()) == 2, 10.0), statuses
            first, again = answers()
            assert first == again and first['goal_key'] == goal_key(data)
            assert generator.trajectories.received == 1  # one goal
            stack.spin_for(1.2)  # past the window: the same bytes are a new goal
            generator._on_multidof(data)
            assert stack.spin_until(lambda: len(answers()) == 3, 10.0), statuses
            assert generator.trajectories.received == 2
            assert answers()[-1]['received'] == '2'
        finally:
            stack.close()
