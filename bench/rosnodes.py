"""The benchmark's own ROS nodes (floors and probes) and helpers; imported by children only.

Every node here runs on the same executor loop as the package's nodes (ros/runner.py:
EventsExecutor driven by spin_once, tickers between events), uses raw subscriptions and
publishes bytes from the package's CDR codecs, with the stack's QoS: the floors differ from
the real nodes only in doing no work.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
import struct
import sys
from typing import Any

from geometry_msgs.msg import AccelStamped, Twist, TwistStamped, Vector3Stamped
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from unicycle_tracking.core.controller.state_layout import STATE_FIELDS
from unicycle_tracking.ros.cdr import (
    Float64ArrayCodec, OdometryCodec, TwistStampedCodec, Vector3StampedCodec, encode_twist)
from unicycle_tracking.ros.qos import STATE_QOS, control_qos
from unicycle_tracking.ros.runner import run_node

__all__ = ['PongRaw', 'PongTyped', 'TrivialController', 'TrivialReference', 'node_main',
           'stamp_of']

_TIME = struct.Struct('<iI')
LOCKSTEP_QOS = control_qos('lockstep')


def stamp_of(data: bytes) -> int:
    """Return the header stamp (ns) of a stamped message's CDR bytes."""
    sec, nsec = _TIME.unpack_from(data, 4)
    return int(sec) * 1_000_000_000 + int(nsec)


class TrivialController(Node):
    """The floor of the lockstep loop: answers odom k with a constant command stamped k.

    With `with_reference` it first waits for the reference and accel of stamp k, as the real
    controller does (same topics, types and QoS); without, it answers odom alone and only
    listens to /clock so that the plant sees its peers. With `outputs` it also publishes what
    the real controller publishes every step, `tracking/error` and `tracking/state` (same
    types, sizes, frame and QoS; constant values stamped k), so that a ratio against it
    compares like with like.
    """

    def __init__(self, *, with_reference: bool, outputs: bool = False, **kwargs: Any) -> None:
        super().__init__('trivial_controller', **kwargs)
        self.with_reference = with_reference
        self.outputs = outputs
        self.codec = TwistStampedCodec('base_link')
        self.cmd_pub = self.create_publisher(TwistStamped, 'cmd_vel', LOCKSTEP_QOS)
        if outputs:
            self.error_codec = Vector3StampedCodec('reference')
            self.state_codec = Float64ArrayCodec(','.join(STATE_FIELDS), len(STATE_FIELDS))
            self.state_values = [0.0] * len(STATE_FIELDS)
            self.error_pub = self.create_publisher(Vector3Stamped, 'tracking/error', STATE_QOS)
            self.state_pub = self.create_publisher(Float64MultiArray, 'tracking/state',
                                                   STATE_QOS)
        self.create_subscription(Odometry, 'odom', self._on_odom, LOCKSTEP_QOS, raw=True)
        self.odom = -1
        self.ref = -1
        self.accel = -1
        self.sent = -1
        if with_reference:
            self.create_subscription(Odometry, 'reference', self._on_ref, LOCKSTEP_QOS,
                                     raw=True)
            self.create_subscription(AccelStamped, 'reference/accel', self._on_accel,
                                     LOCKSTEP_QOS, raw=True)
        else:
            self.create_subscription(Clock, '/clock', self._on_clock, LOCKSTEP_QOS, raw=True)

    def _on_clock(self, data: bytes) -> None:
        pass

    def _try(self) -> None:
        k = self.odom
        if k != self.sent and (not self.with_reference or (self.ref == k and self.accel == k)):
            self.sent = k
            self.cmd_pub.publish(self.codec.encode(k, 1.0, 0.0))
            if self.outputs:
                self.error_pub.publish(self.error_codec.encode(k, 0.0, 0.0, 0.0))
                self.state_values[0] = k * 1e-9
                self.state_pub.publish(self.state_codec.encode(self.state_values))

    def _on_odom(self, data: bytes) -> None:
        self.odom = stamp_of(data)
        if self.odom == self.sent:  # a re-sent step: answer again
            self.cmd_pub.publish(self.codec.encode(self.odom, 1.0, 0.0))
            return
        self._try()

    def _on_ref(self, data: bytes) -> None:
        self.ref = stamp_of(data)
        self._try()

    def _on_accel(self, data: bytes) -> None:
        self.accel = stamp_of(data)
        self._try()


class TrivialReference(Node):
    """The floor of the reference generator: answers /clock k with a constant sample at k."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('trivial_reference', **kwargs)
        self.ref_pub = self.create_publisher(Odometry, 'reference', LOCKSTEP_QOS)
        self.accel_pub = self.create_publisher(AccelStamped, 'reference/accel', LOCKSTEP_QOS)
        self.ref_codec = OdometryCodec('odom', 'reference')
        self.accel_codec = TwistStampedCodec('reference')
        self.create_subscription(Clock, '/clock', self._on_clock, LOCKSTEP_QOS, raw=True)

    def _on_clock(self, data: bytes) -> None:
        k = stamp_of(data)
        self.ref_pub.publish(self.ref_codec.encode(k, 0.0, 0.0, 0.0, 1.0, 1.0, 0.0))
        self.accel_pub.publish(self.accel_codec.encode(k, 0.0, 0.0))


class PongRaw(Node):
    """The latency floor: raw Odometry in on bench/ping, a Twist (bytes) out on bench/pong."""

    def __init__(self, name: str = 'pong_raw', ping: str = 'bench/ping',
                 pong: str = 'bench/pong', **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.reply = encode_twist(1.0, 0.0)
        self.pub = self.create_publisher(Twist, pong, LOCKSTEP_QOS)
        self.create_subscription(Odometry, ping, self._on_ping, LOCKSTEP_QOS, raw=True)

    def _on_ping(self, data: bytes) -> None:
        self.pub.publish(self.reply)


class PongTyped(Node):
    """Plain rclpy: an Odometry message object in, a Twist message object out."""

    def __init__(self, name: str = 'pong_typed', ping: str = 'bench/ping_typed',
                 pong: str = 'bench/pong_typed', **kwargs: Any) -> None:
        super().__init__(name, **kwargs)
        self.pub = self.create_publisher(Twist, pong, LOCKSTEP_QOS)
        self.create_subscription(Odometry, ping, self._on_ping, LOCKSTEP_QOS)

    def _on_ping(self, msg: Odometry) -> None:
        reply = Twist()
        reply.linear.x = msg.twist.twist.linear.x
        self.pub.publish(reply)


NODES: dict[str, Callable[..., Node]] = {
    'trivial_controller': lambda **kw: TrivialController(with_reference=True, **kw),
    'trivial_controller_outputs': lambda **kw: TrivialController(with_reference=True,
                                                                 outputs=True, **kw),
    'trivial_controller_alone': lambda **kw: TrivialController(with_reference=False, **kw),
    'trivial_reference': TrivialReference,
    'pong_raw': PongRaw,
    'pong_typed': PongTyped,
}


def node_main(argv: Sequence[str]) -> int:
    """Run one of NODES as a process with the package's runner: `rosnodes NAME [--ros-args]`."""
    name = argv[0]
    factory = NODES[name]
    return run_node(lambda: factory(), [sys.argv[0], *argv[1:]])


if __name__ == '__main__':
    sys.exit(node_main(sys.argv[1:]))
