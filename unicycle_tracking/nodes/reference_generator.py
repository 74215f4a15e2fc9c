"""reference_generator: publishes the virtual robot (16) of a scenario's profile.

Publishes
- `reference` (nav_msgs/Odometry): pose in `odom_frame_id`, twist (v_r, omega_r) in the
  reference's own frame (child_frame_id `reference`);
- `reference/accel` (geometry_msgs/AccelStamped): accel.linear.x = v_r', accel.angular.z =
  omega_r', with the same stamp, for the controller's analytic alpha'.
Lockstep mode: one sample per `/clock` tick, for exactly that time (profile time = sim time).
A tick it has already answered (the plant re-sent a step) is skipped and counted as `resent`:
no sample is ever published twice (the transient-local QoS already delivered it).
Realtime mode: samples at `reference_rate`, stamped with the node clock; profile time t = 0
is the moment the controller (`start_with`, a lifecycle node) is active, so the robot is
asked to follow the trajectory from when it may move; it ends after `duration`.
"""

from __future__ import annotations

import math
import time
from typing import Any, Sequence

from geometry_msgs.msg import AccelStamped
from lifecycle_msgs.msg import State
from lifecycle_msgs.srv import GetState
from nav_msgs.msg import Odometry
from rclpy.parameter import Parameter
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

from ..core.config import ReferenceConfig
from ..core.scenario import profile_from_params
from ..ros.cdr import CdrError, OdometryCodec, TwistStampedCodec, decode_clock
from ..ros.parameters import declare_parameters, parameter_values, profile_parameter_names
from ..ros.qos import control_qos
from ..ros.runner import Ticker, TickingNode, run_node

__all__ = ['ReferenceGenerator', 'main']

# Realtime: seconds to wait for the answer to a lifecycle get_state before asking again (and
# the longest wait between two questions while the client reports no server ready).
STATE_TIMEOUT = 1.0



class ReferenceGenerator(TickingNode):
    """Samples the profile and publishes each sample with its accelerations."""

    PARAMETERS = tuple(dict.fromkeys((*profile_parameter_names(),
                                      *ReferenceConfig.parameter_names())))

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('reference_generator', **kwargs)
        declare_parameters(self, self.PARAMETERS)
        params = parameter_values(self, self.PARAMETERS)
        where = f'node {self.get_name()}'
        self.profile = profile_from_params(params, where=where)
        self.config = config = ReferenceConfig.from_params(params, where=where)
        self.mode = config.mode
        self.duration = config.duration
        self.frame_id = config.odom_frame_id
        qos = control_qos(self.mode)
        self.reference_pub = self.create_publisher(Odometry, 'reference', qos)
        self.accel_pub = self.create_publisher(AccelStamped, 'reference/accel', qos)
        self.reference_codec = OdometryCodec(self.frame_id, 'reference')
        self.accel_codec = TwistStampedCodec('reference')  # AccelStamped: the same layout
        self.tickers: list[Ticker] = []
        self.start_ns: int | None = None
        self.published = 0
        self.answered_ns: int | None = None  # lockstep: the last /clock stamp answered
        self.resent = 0  # lockstep: /clock ticks skipped because they were answered already
        if self.mode == 'lockstep':
            if not self.get_parameter('use_sim_time').value:
                self.set_parameters([Parameter('use_sim_time', value=True)])
            self.create_subscription(Clock, '/clock', self._on_clock, qos, raw=True)
        else:
            self.tickers.append(Ticker(1.0 / config.reference_rate, self._on_tick))
            start_with = config.start_with
            self.state_client = self.create_client(
                GetState, f'/{start_with.lstrip("/")}/get_state') if start_with else None
            self.state_future: Future | None = None
            self.state_asked_at = -math.inf  # steady time of the last question
            self.shared_checked_at = -math.inf  # and of the last look for other servers

    def _publish(self, stamp_ns: int, t: float) -> None:
        ref = self.profile.sample(t)
        half = 0.5 * ref.theta
        self.reference_pub.publish(self.reference_codec.encode(
            stamp_ns, ref.x, ref.y, math.sin(half), math.cos(half), ref.v, ref.omega))
        self.accel_pub.publish(self.accel_codec.encode(stamp_ns, ref.dv, ref.domega))
        self.published += 1

    def _on_clock(self, data: bytes) -> None:
        try:
            stamp_ns = decode_clock(data)
        except CdrError:
            return
        if self.answered_ns is not None and stamp_ns <= self.answered_ns:
            self.resent += 1
            if stamp_ns < self.answered_ns:
                self.get_logger().warning(
                    f'/clock went back to {stamp_ns * 1e-9:.3f} s after '
                    f'{self.answered_ns * 1e-9:.3f} s: ignored', throttle_duration_sec=1.0)
            return
        self.answered_ns = stamp_ns
        t = stamp_ns * 1e-9
        if t <= self.duration + 1e-9:
            self._publish(stamp_ns, t)

    def _ready_to_start(self) -> bool:
        """Whether the controller is active (or, without start_with, listening)."""
        if self.reference_pub.get_subscription_count() == 0:
            return False
        if self.state_client is None:
            return True
        now = time.monotonic()
        future = self.state_future
        if future is not None and future.done():
            self.state_future = None
            result = future.result()
            if result is not None and result.current_state.id == State.PRIMARY_STATE_ACTIVE:
                return True
        elif future is not None and now - self.state_asked_at > STATE_TIMEOUT:
            # The response was lost (a service answers only a client it has matched within
            # 100 ms): ask again rather than wait for it for ever.
            self.state_client.remove_pending_request(future)
            self.state_future = None
        # Ask as soon as the client sees a server, and at least once per STATE_TIMEOUT even if
        # it sees none: rmw_fastrtps reports no server ready while the domain's numbers of
        # get_state request readers and response writers differ, as another node of that name
        # (one never spun, one being discovered or leaving) makes them do for seconds. Only
        # an active answer starts the reference; one that never comes costs a question.
        if self.state_future is None and (self.state_client.service_is_ready()
                                          or now - self.state_asked_at > STATE_TIMEOUT):
            self._warn_if_shared(now)
            self.state_future = self.state_client.call_async(GetState.Request())
            self.state_asked_at = now
        return False

    def _warn_if_shared(self, now: float) -> None:
        """Warn (a look per STATE_TIMEOUT) when start_with's get_state has several servers."""
        if self.state_client is None or now - self.shared_checked_at < STATE_TIMEOUT:
            return
        self.shared_checked_at = now
        name = self.state_client.service_name
        servers = self.count_services(name)
        if servers > 1:
            self.get_logger().warning(
                f'{servers} servers of {name} in this domain: the reference starts on the '
                'first active answer (another stack in this ROS domain?)',
                throttle_duration_sec=10.0)

    def _on_tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self.start_ns is None:
            if not self._ready_to_start():
                return
            self.start_ns = now_ns
            self.get_logger().info('realtime: the reference starts now (t = 0)')
        t = (now_ns - self.start_ns) * 1e-9
        if t <= self.duration:
            self._publish(now_ns, t)


def main(args: Sequence[str] | None = None) -> int:
    """Run the reference_generator node."""
    return run_node(ReferenceGenerator, args)
