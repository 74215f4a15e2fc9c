"""tools/odom_relay.py: best-effort odometry in, the same messages out on a reliable topic."""

from __future__ import annotations

from pathlib import Path
import signal
import subprocess
import sys
import time
from typing import Any

import pytest
from helpers.ros import collect

from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.node import Node  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402

from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402

pytestmark = pytest.mark.ros

RELAY = Path(__file__).resolve().parents[1] / 'tools' / 'odom_relay.py'


def test_relay_makes_best_effort_odometry_reliable(tmp_path: Path) -> None:
    err = tmp_path / 'relay.err'
    with err.open('w') as stderr:
        relay = subprocess.Popen([sys.executable, str(RELAY), '--ros-args', '-r',
                                  'odom_in:=/base/odom', '-r', 'odom_out:=/odom_reliable'],
                                 stdout=subprocess.DEVNULL, stderr=stderr)
    with private_context() as ctx:
        node = Node('relay_probe', context=ctx)
        best_effort = node.create_publisher(Odometry, '/base/odom', QoSProfile(
            depth=10, reliability=ReliabilityPolicy.BEST_EFFORT))
        got: list[Any] = []
        reliable = collect(node, Odometry, '/odom_reliable', got)  # reliable, as the controller
        # Without the relay the two never match: a reliable reader refuses a best-effort writer.
        direct: list[Any] = []
        collect(node, Odometry, '/base/odom', direct)
        stack = NodeStack(ctx, [node])
        try:
            assert stack.spin_until(lambda: best_effort.get_subscription_count() >= 1
                                    and reliable.get_publisher_count() >= 1
                                    or relay.poll() is not None, 30.0), err.read_text()
            assert relay.poll() is None, err.read_text()
            sent = 0
            deadline = time.monotonic() + 30.0
            while len(got) < 20 and time.monotonic() < deadline:
                msg = Odometry()
                msg.header.frame_id = 'odom'
                msg.pose.pose.position.x = float(sent)
                best_effort.publish(msg)
                sent += 1
                stack.spin_for(0.01)
            assert len(got) >= 20, (sent, len(got))
            xs = [m.pose.pose.position.x for m in got]
            assert xs == sorted(xs) and all(x == int(x) for x in xs)  # whole messages, in order
            assert direct == []
        finally:
            stack.close()
            if relay.poll() is None:
                relay.send_signal(signal.SIGINT)
            status = relay.wait(timeout=15.0)
    assert status == 0, err.read_text()
    assert 'relaying /base/odom (best effort) to /odom_reliable (reliable)' in err.read_text()
