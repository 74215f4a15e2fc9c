"""reference_generator: publishes the virtual robot (16) of a scenario's profile.

Publishes
- `reference` (nav_msgs/Odometry): pose in `odom_frame_id`, twist (v_r, omega_r) in the
  reference's own frame (child_frame_id `reference`);
- `reference/accel` (geometry_msgs/AccelStamped): accel.linear.x = v_r', accel.angular.z =
  omega_r', with the same stamp, for the controller's analytic alpha';
- `reference_path` (nav_msgs/Path, latched): the current trajectory (core.trajectory), whose
  last pose is where the reference ends: the controller stops there.
Lockstep mode: one sample per `/clock` tick, for exactly that time (profile time = sim time).
Realtime mode: samples at `reference_rate`, stamped with the node clock; profile time t = 0
is the moment the controller (`start_with`, a lifecycle node) is active, so the robot is
asked to follow the trajectory from when it may move; it ends after `duration`.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

from geometry_msgs.msg import AccelStamped
from lifecycle_msgs.msg import State
from lifecycle_msgs.srv import GetState
from nav_msgs.msg import Odometry, Path
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

from ..core.scenario import profile_from_params
from ..core.trajectory import Segment, Timeline, duration_ns
from ..ros.cdr import CdrError, OdometryCodec, TwistStampedCodec, decode_clock
from ..ros.parameters import declare_parameters, parameter_values, profile_parameter_names
from ..ros.qos import LATCHED_QOS, control_qos
from ..ros.runner import Ticker, run_node
from ..ros.trajectory_msgs import path_message

__all__ = ['ReferenceGenerator', 'main']


class ReferenceGenerator(Node):
    """Samples the profile and publishes each sample with its accelerations."""

    PARAMETERS = (*profile_parameter_names(), 'mode', 'reference_rate', 'odom_frame_id',
                  'start_with')

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('reference_generator', **kwargs)
        declare_parameters(self, self.PARAMETERS)
        params = parameter_values(self, self.PARAMETERS)
        self.profile = profile_from_params(params, where=f'node {self.get_name()}')
        self.mode = params.get('mode', 'lockstep')
        self.duration = float(params.get('duration', 20.0))
        self.frame_id = params.get('odom_frame_id', 'odom')
        qos = control_qos(self.mode)
        self.reference_pub = self.create_publisher(Odometry, 'reference', qos)
        self.accel_pub = self.create_publisher(AccelStamped, 'reference/accel', qos)
        self.reference_codec = OdometryCodec(self.frame_id, 'reference')
        self.accel_codec = TwistStampedCodec('reference')  # AccelStamped: the same layout
        self.tickers: list[Ticker] = []
        self.start_ns: int | None = None
        self.published = 0
        self.timeline = Timeline()
        self.path_pub = self.create_publisher(Path, 'reference_path', LATCHED_QOS)
        self._path_key: tuple[int, int] | None = None
        if self.mode == 'lockstep':
            self._start_profile(0)  # profile time = sim time
            if not self.get_parameter('use_sim_time').value:
                self.set_parameters([Parameter('use_sim_time', value=True)])
            self.create_subscription(Clock, '/clock', self._on_clock, qos, raw=True)
        else:
            rate = float(params.get('reference_rate', 100.0))
            self.tickers.append(Ticker(1.0 / rate, self._on_tick))
            start_with = str(params.get('start_with', 'tracking_controller'))
            self.state_client = self.create_client(
                GetState, f'/{start_with.lstrip("/")}/get_state') if start_with else None
            self.state_future: Future | None = None

    def _on_clock(self, data: bytes) -> None:
        try:
            stamp_ns = decode_clock(data)
        except CdrError:
            return
        self._publish_at(stamp_ns)

    # -- the timeline (core.trajectory) ----------------------------------------------------

    def _start_profile(self, start_ns: int) -> None:
        """Put the scenario's profile on the timeline from start_ns for `duration`."""
        self.timeline.replace(Segment(start_ns, start_ns + duration_ns(self.duration),
                                      self.profile, label='scenario profile'))
        self._publish_path(start_ns)

    def _publish_at(self, stamp_ns: int) -> None:
        """Publish the timeline's sample at stamp_ns, if a trajectory plays then."""
        segment = self.timeline.segment_at(stamp_ns)
        if segment is None:
            return
        if self._path_key != (self.timeline.version, self._stretch_start(stamp_ns)):
            self._publish_path(stamp_ns)  # a new stretch begins after a pause
        sample = segment.sample(stamp_ns)
        half = 0.5 * sample.theta
        self.reference_pub.publish(self.reference_codec.encode(
            stamp_ns, sample.x, sample.y, math.sin(half), math.cos(half), sample.v,
            sample.omega))
        self.accel_pub.publish(self.accel_codec.encode(stamp_ns, sample.dv, sample.domega))
        self.published += 1

    def _stretch_start(self, stamp_ns: int) -> int:
        stretch = self.timeline.stretch(stamp_ns)
        return stretch[0].start_ns if stretch else -1

    def _publish_path(self, stamp_ns: int) -> None:
        """Publish the current stretch of the timeline on reference_path (latched)."""
        self._path_key = (self.timeline.version, self._stretch_start(stamp_ns))
        header_ns, poses = self.timeline.path(stamp_ns)
        self.path_pub.publish(path_message(self.frame_id, header_ns, poses))

    def _ready_to_start(self) -> bool:
        """Whether the controller is active (or, without start_with, listening)."""
        if self.reference_pub.get_subscription_count() == 0:
            return False
        if self.state_client is None:
            return True
        future = self.state_future
        if future is not None and future.done():
            self.state_future = None
            result = future.result()
            if result is not None and result.current_state.id == State.PRIMARY_STATE_ACTIVE:
                return True
        if self.state_future is None and self.state_client.service_is_ready():
            self.state_future = self.state_client.call_async(GetState.Request())
        return False

    def _on_tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self.start_ns is None:
            if not self._ready_to_start():
                return
            self.start_ns = now_ns
            self.get_logger().info('realtime: the reference starts now (t = 0)')
            self._start_profile(now_ns)
        self._publish_at(now_ns)


def main(args: Sequence[str] | None = None) -> int:
    """Run the reference_generator node."""
    return run_node(ReferenceGenerator, args)
