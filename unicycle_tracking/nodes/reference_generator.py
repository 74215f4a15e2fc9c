"""reference_generator: the virtual robot (16), from the profile and received trajectories.

Subscribes `reference_trajectory` (trajectory_msgs/MultiDOFJointTrajectory) and
`reference_trajectory/path` (nav_msgs/Path), raw: a received trajectory replaces the current
one from its start time (blended onto from the current reference), one starting in the past
is trimmed, an empty one ends the reference; a bad one is refused with its reason on
/diagnostics and in the log, and the current one stays (core.trajectory.timeline; docs/
trajectories.md). Realtime, they are decoded and planned on a worker thread and applied on
the next tick, after its sample. Each is a goal whose outcome (core.trajectory.goals) is judged
against `odom` and reported like the answer. `trajectory.initial: none` waits for the first
of them instead of playing the scenario's profile.
Publishes
- `reference` (nav_msgs/Odometry): pose in `odom_frame_id`, twist (v_r, omega_r) in the
  reference's own frame (child_frame_id `reference`);
- `reference/accel` (geometry_msgs/AccelStamped): accel.linear.x = v_r', accel.angular.z =
  omega_r', with the same stamp, for the controller's analytic alpha';
- `reference_path` (nav_msgs/Path, latched): the current trajectory (core.trajectory.timeline),
  whose last pose is where the reference ends: the controller stops there (realtime: again
  every 0.5 s while it plays, for a reader that lost it);
- `/diagnostics`: each received trajectory, accepted (OK, or WARN for a start outside the
  admissible region) or refused (WARN, with the reason); the same status, latched, on
  `reference_trajectory/status` (diagnostic_msgs/DiagnosticStatus), whose `received` value
  counts them (`unicycle-tracking send` waits for it to go up).
Lockstep mode: one sample per `/clock` tick, for exactly that time (profile time = sim time),
stamped with the stamp of that /clock message. It does not set `use_sim_time`: rclpy's
TimeSource would add a second, typed subscription to the /clock it already receives raw
(docs/time_and_alignment.md). Its "now" in lockstep (a run-time trajectory stamped zero, the
stamps of its /diagnostics) is the last /clock stamp it answered.
A tick it has already answered (the plant re-sent a step) is skipped and counted as `resent`:
no sample is ever published twice (the transient-local QoS already delivered it).
Realtime mode: samples at `reference_rate`, stamped with the node clock; profile time t = 0
is the moment the controller (`start_with`, a lifecycle node) is active, so the robot is
asked to follow the trajectory from when it may move; it ends after `duration`.
"""

from __future__ import annotations

import math
import queue
import sys
import threading
import time
from typing import Any, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import AccelStamped
from lifecycle_msgs.msg import State
from lifecycle_msgs.srv import GetState
from nav_msgs.msg import Odometry, Path
from rclpy.task import Future
from rosgraph_msgs.msg import Clock
from trajectory_msgs.msg import MultiDOFJointTrajectory

from ..core.geometry import quaternion_yaw, yaw_quaternion
from ..core.law.cascade import Gains
from ..core.lockstep import Tick, clock_tick
from ..core.naming import qualified_name
from ..core.params.config import ReferenceConfig, node_parameters
from ..core.params.scenario import profile_from_params
from ..core.reference.profile import ReferenceSample
from ..core.trajectory.goals import KEEP, GoalEvent, GoalTolerance, goal_key
from ..core.trajectory.redelivery import Redeliveries
from ..core.trajectory.timeline import (
    Acceptance, Decision, PathTiming, Segment, Timeline, TrajectoryError, TrajectoryInput,
    TrajectoryManager, duration_ns)
from ..ros import steptrace
from ..ros.cdr import CdrError, OdometryCodec, TwistStampedCodec, decode_clock
from ..ros.conversions import ns_to_time
from ..ros.diagnostics import key_values, make_array, make_status
from ..ros.graph import publisher_reaches
from ..ros.parameters import declare_parameters, parameter_values
from ..ros.path_codec import encode_path
from ..ros.qos import CONTROL_QOS, LATCHED_QOS, STATE_QOS, control_qos
from ..ros.runner import Ticker, TickingNode, run_node
from ..ros.trajectory_msgs import decode_multidof, decode_path, point_count

__all__ = ['ReferenceGenerator', 'main']

# Realtime: seconds to wait for the answer to a lifecycle get_state before asking again (and
# the longest wait between two questions while the client reports no server ready).
STATE_TIMEOUT = 1.0
# Realtime: seconds without any server of start_with's get_state before a warning names it.
MISSING_GRACE = 5.0
# Realtime: the interpreter's thread switch interval while the worker plans (s).
PLAN_SWITCH_INTERVAL = 0.0005
# Lockstep: how often the outputs' matching is checked before /clock is subscribed, and how
# long the node named by start_with may be missing before the generator answers without it.
CONNECT_PERIOD = 0.01
CONNECT_GRACE = 10.0
# A trajectory whose bytes equal one received less than this long before (s, from its last
# copy) is a re-delivery: a sender that got no answer publishes again (send does every
# 2 s), since a volatile reader that matches a writer late never gets what it missed.
DUPLICATE_WINDOW = 10.0
# Realtime: the playing path is published again this often (ns). A reliable sample lost by
# a reader (a controller stopped for a while, its queue overrun) is otherwise recovered at
# DDS's next heartbeat, up to 3 s later: the chaos soak saw a controller resume tracking
# 2 s after its SIGCONT, waiting for the path of a trajectory accepted while it was stopped.
# Twice a second keeps that within the 1 s in which tracking must resume.
PATH_REFRESH_NS = 500_000_000



class ReferenceGenerator(TickingNode):
    """Samples the profile and publishes each sample with its accelerations."""

    PARAMETERS = node_parameters()['reference_generator']

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('reference_generator', **kwargs)
        steptrace.start(self.get_name())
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
        self.trajectories = self._trajectory_manager(config)
        self.path_pub = self.create_publisher(Path, 'reference_path', LATCHED_QOS)
        self._path_key: tuple[int, int] | None = None
        self._path_sent_ns = 0  # when the path was last published (its stamp_ns)
        self.last_sample: ReferenceSample | None = None
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', STATE_QOS)
        self.status_pub = self.create_publisher(DiagnosticStatus, 'reference_trajectory/status',
                                                LATCHED_QOS)
        self.status_pub.publish(self._status(DiagnosticStatus.OK, 'no trajectory received'))
        # Raw: a long trajectory is decoded on the worker, not here (core.trajectory_msgs).
        self.create_subscription(MultiDOFJointTrajectory, 'reference_trajectory',
                                 self._on_multidof, CONTROL_QOS, raw=True)
        self.create_subscription(Path, 'reference_trajectory/path', self._on_path, CONTROL_QOS,
                                 raw=True)
        # The robot's odometry: a received trajectory's start is checked against it, and each
        # goal's outcome judged by it. Kept raw; decoded only when needed (cheap per step).
        # Lockstep subscribes once a trajectory arrives: the paper's scenario runs keep the
        # graph they had (no reader of the plant's odometry here).
        self._odom_data: bytes | None = None
        self._odom_qos = qos
        self._odom_sub: Any = None
        if self.mode != 'lockstep':
            self._subscribe_odom()
        # Realtime: trajectories are planned on a worker thread (numpy/scipy only, never
        # rclpy), so that the reference stream never pauses while a long one is fitted; the
        # tick applies the results in the order they were received.
        self._jobs: queue.Queue[Any] = queue.Queue()
        self._planned: queue.Queue[Any] = queue.Queue()
        self._worker: threading.Thread | None = None
        self._in_flight = 0  # jobs put and not yet applied (executor thread only)
        self._stopped_before = 0  # an empty trajectory of this id came before their plans
        # Copies of a trajectory received before (core.trajectory.redelivery), as many as the goals
        # listed (core.trajectory.goals.KEEP), and some.
        self.copies: Redeliveries[DiagnosticStatus] = Redeliveries(DUPLICATE_WINDOW, 4 * KEEP)
        if self.mode != 'lockstep':
            self._worker = threading.Thread(target=self._plan_loop, name='trajectory planner',
                                            daemon=True)
            self._worker.start()
        # The scenario's profile plays first (lockstep at once; realtime when start_with is
        # active), unless trajectory.initial is none or a received trajectory came first.
        self.profile_pending = config.trajectory_initial == 'profile'
        # The node named by start_with, resolved in this node's namespace (a relative name, as
        # the default, means this robot's controller).
        self.start_with_node = qualified_name(self.get_namespace(), config.start_with) \
            if config.start_with else None
        self.answered_ns: int | None = None  # lockstep: the last /clock stamp answered
        self.resent = 0  # lockstep: /clock ticks skipped because they were answered already
        if self.mode == 'lockstep':
            if self.profile_pending:
                self._start_profile(0)  # profile time = sim time
            # /clock is subscribed once the samples reach their reader: the plant steps only
            # when the generator subscribes /clock, so no step is answered into a graph still
            # being discovered (the sample would come seconds later, by the late-joiner path).
            self._clock_qos = qos
            self._reader = self.start_with_node
            self._connect_since = time.monotonic()
            self._connector = self.add_ticker(CONNECT_PERIOD, self._connect_lockstep)
        else:
            self.tickers.append(Ticker(1.0 / config.reference_rate, self._on_tick))
            self.state_client = self.create_client(
                GetState, f'{self.start_with_node}/get_state') if self.start_with_node else None
            self.state_future: Future | None = None
            self.missing_since: float | None = None  # steady time start_with was first missing
            self.state_asked_at = -math.inf  # steady time of the last question
            self.shared_checked_at = -math.inf  # and of the last look for other servers

    def _connect_lockstep(self) -> None:
        """Subscribe /clock once reference and accel have matched their readers (lockstep).

        Every subscription the graph shows must be matched, and the reference's must include
        the node named by start_with (the controller). If that node stays missing for
        CONNECT_GRACE seconds while other readers are matched, the generator answers anyway,
        with a warning that names it.
        """
        accel_subs = len(self.get_subscriptions_info_by_topic(self.accel_pub.topic_name))
        accel_ready = self.accel_pub.get_subscription_count() >= accel_subs
        if publisher_reaches(self, self.reference_pub, self._reader) and accel_ready:
            pass
        elif (self._reader is not None and accel_ready
              and time.monotonic() - self._connect_since > CONNECT_GRACE
              and publisher_reaches(self, self.reference_pub)):
            self.get_logger().warning(
                f'{self._reader} (start_with) has not subscribed reference after '
                f'{CONNECT_GRACE:g} s: answering /clock for the readers there are')
        else:
            return
        self.remove_ticker(self._connector)
        self.create_subscription(Clock, '/clock', self._on_clock, self._clock_qos, raw=True)

    def _on_clock(self, data: bytes) -> None:
        try:
            stamp_ns = decode_clock(data)
        except CdrError:
            return
        steptrace.trace(steptrace.CLOCK, stamp_ns)
        tick = clock_tick(stamp_ns, self.answered_ns)
        if tick is not Tick.NEW:
            self.resent += 1
            if tick is Tick.BACK:
                self.get_logger().warning(
                    f'/clock went back to {stamp_ns * 1e-9:.3f} s after '
                    f'{self.answered_ns * 1e-9:.3f} s: ignored', throttle_duration_sec=1.0)
            return
        self.answered_ns = stamp_ns
        self._publish_at(stamp_ns)
        self._judge_goals(stamp_ns)

    # -- the timeline (core.trajectory.timeline) --------------------------------------------------

    @property
    def timeline(self) -> Timeline:
        """The trajectories the generator plays."""
        return self.trajectories.timeline

    def _trajectory_manager(self, config: ReferenceConfig) -> TrajectoryManager:
        timing = PathTiming(config.trajectory_v_max, config.trajectory_accel_max,
                            config.trajectory_v_min)
        acceptance = Acceptance(config.limits, config.trajectory_retime,
                                config.trajectory_blend_time, config.trajectory_max_start_error)
        tolerance = GoalTolerance(config.goal_tolerance_xy, config.goal_tolerance_yaw,
                                  config.goal_time_tolerance)
        return TrajectoryManager(self.frame_id, timing=timing,
                                 gains=Gains(config.k_e, config.k_mu),
                                 q1_factor=config.q1_factor, acceptance=acceptance,
                                 tolerance=tolerance)

    def _start_profile(self, start_ns: int) -> None:
        """Put the scenario's profile on the timeline from start_ns for `duration`."""
        self.profile_pending = False
        self.timeline.replace(Segment(start_ns, start_ns + duration_ns(self.duration),
                                      self.profile, label='scenario profile'))
        self._publish_path(start_ns)

    # -- trajectories received at run time --------------------------------------------------

    def _on_multidof(self, data: bytes) -> None:
        self._receive(data, decode_multidof, 'MultiDOFJointTrajectory')

    def _on_path(self, data: bytes) -> None:
        self._receive(data, decode_path, 'Path')

    def now_ns(self) -> int:
        """Return the time now: in lockstep the last /clock stamp answered (sim time)."""
        if self.mode == 'lockstep':
            return self.answered_ns or 0
        return self.get_clock().now().nanoseconds

    def _subscribe_odom(self) -> None:
        if self._odom_sub is None:
            self._odom_sub = self.create_subscription(Odometry, 'odom', self._on_odom,
                                                      self._odom_qos, raw=True)

    def _on_odom(self, data: bytes) -> None:
        self._odom_data = data

    def robot_pose(self) -> tuple[int, float, float, float] | None:
        """Return the latest odometry (stamp_ns, x, y, theta), or None (none, or malformed)."""
        data = self._odom_data
        if data is None:
            return None
        try:
            stamp, x, y, qx, qy, qz, qw, _, _ = OdometryCodec.decode(data)
        except CdrError:
            return None
        theta = quaternion_yaw(qx, qy, qz, qw)
        if theta is None or not (math.isfinite(x) and math.isfinite(y)):
            return None
        return stamp, x, y, theta

    def _receive(self, data: bytes, decode: Any, kind: str) -> None:
        """Take a received trajectory's bytes: plan it here (lockstep) or on the worker."""
        key = goal_key(data)
        ago = self.copies.repeat_of(key, time.monotonic())
        if ago is not None:
            answer = self.copies.answer(key)
            self.get_logger().info(
                f'{kind} {key}: the bytes of one received {ago:.1f} s ago, a re-delivery and '
                'not a new goal' + ('; answered again' if answer is not None else ''))
            if answer is not None:
                self._publish_status(answer)
            return
        now_ns = self.now_ns()
        self._subscribe_odom()
        goal_id = self.trajectories.begin()
        self.copies.begin(goal_id, key)
        # An untimed path continues from the reference playing now: read it here, where the
        # timeline is changed, not on the worker.
        job = (data, decode, kind, goal_id, now_ns, self.timeline.sample(now_ns))
        if self._worker is None:
            self._apply(*self._plan(*job))
            return
        if self._in_flight and point_count(data, kind) == 0:
            # A stop does not wait behind trajectories still being planned: it applies now,
            # and those (received before it) are refused when their plan comes back.
            self._stopped_before = goal_id
            self._apply(*self._plan(*job))
            return
        self._in_flight += 1
        self._jobs.put(job)

    def _plan(self, data: bytes, decode: Any, kind: str, goal_id: int, now_ns: int,
              current: ReferenceSample | None) -> tuple[Any, ...]:
        """Decode and plan one trajectory (core and CDR only: the worker may run it)."""
        inp: TrajectoryInput | None = None
        planned: Any = None
        try:
            inp = decode(data)
            if inp is not None and not inp.empty:
                planned = self.trajectories.plan(inp, now_ns, goal_id, current)
        except TrajectoryError as exc:
            planned = exc
        except Exception as exc:  # noqa: BLE001 - reported, never lost
            planned = TrajectoryError(f'planning failed: {type(exc).__name__}: {exc}')
        return inp, kind, goal_id, now_ns, planned

    def _plan_loop(self) -> None:
        """Plan each received trajectory (the worker thread), hand the result back.

        While it plans, the interpreter switches threads every PLAN_SWITCH_INTERVAL instead
        of every 5 ms: the executor thread, which publishes the reference, then waits at most
        that long for the GIL each time it needs it (a CPU-bound thread otherwise makes it
        wait up to 5 ms at each of a tick's several acquisitions).
        """
        default = sys.getswitchinterval()
        while True:
            job = self._jobs.get()
            if job is None:
                return
            sys.setswitchinterval(min(default, PLAN_SWITCH_INTERVAL))
            try:
                result = self._plan(*job)
            finally:
                sys.setswitchinterval(default)
            self._planned.put(result)

    def _apply_planned(self) -> None:
        """Apply what the worker planned, in the order received (the tick calls this)."""
        while True:
            try:
                result = self._planned.get_nowait()
            except queue.Empty:
                return
            self._in_flight -= 1
            self._apply(*result)

    def _apply(self, inp: TrajectoryInput | None, kind: str, goal_id: int, received_ns: int,
               planned: Any) -> None:
        """Apply a planned trajectory (or its refusal) now, and report it."""
        now_ns = self.now_ns()
        robot = self.robot_pose()
        if robot is not None:  # the goal it may replace is judged on the latest pose
            for event in self.trajectories.goals.observe(*robot):
                self._report_event(event)
        if inp is None:  # a malformed message
            decision = self.trajectories.refuse(str(planned), now_ns, kind, goal_id)
        elif goal_id < self._stopped_before:
            decision = self.trajectories.cancel(
                goal_id, kind, f'by an empty trajectory (goal {self._stopped_before}) before '
                'it was planned', now_ns)
        else:
            decision = self.trajectories.complete(
                inp, goal_id, now_ns, None if robot is None else robot[1:], planned,
                received_ns)
        if decision.accepted:
            self.profile_pending = False
            if self.mode == 'lockstep':
                self._publish_path(now_ns)
            # Realtime: the next tick publishes it, after its sample (see _publish_at).
        self._report(decision)

    def _judge_goals(self, now_ns: int) -> None:
        """Judge the goals past their end against the latest odometry; report outcomes."""
        goals = self.trajectories.goals
        active = goals.active
        if not active or all(g.end_ns is None or g.end_ns > now_ns for g in active):
            return
        events: list[GoalEvent] = []
        robot = self.robot_pose()
        if robot is not None:
            events.extend(goals.observe(*robot))
        events.extend(goals.expire(now_ns))
        for event in events:
            self._report_event(event)

    def _report(self, decision: Decision) -> None:
        """Log a received trajectory's fate and put it on /diagnostics."""
        logger = self.get_logger()
        level = DiagnosticStatus.OK
        message = decision.message if not decision.accepted else f'accepted {decision.message}'
        if not decision.accepted:
            level = DiagnosticStatus.WARN
            logger.warning(f'{message}; the current trajectory stays')
        elif decision.warning:
            level = DiagnosticStatus.WARN
            message = f'{message}; {decision.warning}'
            logger.warning(message)
        else:
            logger.info(message)
        own = [e for e in decision.events if e.goal.id == decision.goal_id]
        for event in decision.events:  # the goals it replaced or stopped, first
            if event.goal.id != decision.goal_id:
                self._report_event(event)
        event = own[-1] if own else None
        if event is not None and event.goal.done and decision.accepted:
            self._report_event(event)  # an empty trajectory's own goal: succeeded at once
        # The answer last: the latched status then says accepted (or refused) and why.
        answer = self._status(level, message, event)
        self.copies.answered(decision.goal_id, answer)  # a re-delivered copy gets it again
        self._publish_status(answer)

    def _report_event(self, event: GoalEvent) -> None:
        """Log a goal's outcome and publish it (latched status and /diagnostics)."""
        level = DiagnosticStatus.OK if event.level_ok else DiagnosticStatus.WARN
        if event.level_ok:
            self.get_logger().info(event.message)
        else:
            self.get_logger().warning(event.message)
        self._publish_status(self._status(level, event.message, event))

    def _publish_status(self, status: DiagnosticStatus) -> None:
        self.status_pub.publish(status)
        self.diag_pub.publish(make_array([status], ns_to_time(self.now_ns())))

    def _status(self, level: bytes, message: str, event: GoalEvent | None = None
                ) -> DiagnosticStatus:
        m = self.trajectories
        end = self.timeline.end_ns
        values = {'received': str(m.received), 'accepted': str(m.accepted),
                  'refused': str(m.refused), 'end_ns': '' if end is None else str(end),
                  'goals': m.goals.summary()}
        if event is not None:
            goal = event.goal
            values.update(goal_id=str(goal.id),
                          goal_event='accepted' if goal.state == 'active' else goal.state,
                          goal_key=self.copies.key(goal.id))
            if goal.state not in ('active', 'refused'):
                values.update(goal_error_xy=repr(goal.error_xy),
                              goal_error_yaw=repr(goal.error_yaw))
        else:
            values.update(goal_id='', goal_event='')
        return make_status(self, 'trajectory', level, message, key_values(values))

    def _publish_at(self, stamp_ns: int) -> None:
        """Publish the timeline's sample at stamp_ns, if a trajectory plays then."""
        segment = self.timeline.segment_at(stamp_ns)
        if segment is None:
            if (self._path_key[0] if self._path_key else 0) != self.timeline.version:
                self._publish_path(stamp_ns)  # the timeline changed (an empty trajectory)
            return
        if self.mode == 'lockstep' and \
                self._path_key != (self.timeline.version, self._stretch_key(stamp_ns)):
            self._publish_path(stamp_ns)  # lockstep: the end before the step it decides
        sample = segment.sample(stamp_ns)
        self.last_sample = sample
        _, _, qz, qw = yaw_quaternion(sample.theta)
        self.reference_pub.publish(self.reference_codec.encode(
            stamp_ns, sample.x, sample.y, qz, qw, sample.v, sample.omega))
        self.accel_pub.publish(self.accel_codec.encode(stamp_ns, sample.dv, sample.domega))
        steptrace.trace(steptrace.REFERENCE, stamp_ns)
        self.published += 1
        # After the sample, never before it: a long path takes milliseconds to publish.
        if self._path_key != (self.timeline.version, self._stretch_key(stamp_ns)):
            self._publish_path(stamp_ns)  # a new trajectory, or a new stretch after a pause
        elif self.mode != 'lockstep' and stamp_ns - self._path_sent_ns >= PATH_REFRESH_NS:
            self._publish_path(stamp_ns)  # again: a reader that lost it has it in 0.5 s

    def _stretch_key(self, stamp_ns: int) -> int:
        """Return what identifies the stretch current at stamp_ns: its last segment's start."""
        stretch = self.timeline.stretch(stamp_ns)
        return stretch[-1].start_ns if stretch else -1

    def _publish_path(self, stamp_ns: int) -> None:
        """Publish the current stretch of the timeline on reference_path (latched)."""
        self._path_key = (self.timeline.version, self._stretch_key(stamp_ns))
        self._path_sent_ns = stamp_ns
        header_ns, poses = self.timeline.path(stamp_ns)
        self.path_pub.publish(encode_path(self.frame_id, header_ns, poses))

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
        """Warn (a look per STATE_TIMEOUT) when start_with's get_state has no or several servers.

        None for MISSING_GRACE seconds: the named node does not exist (a start_with that
        names another namespace's controller, say), and the reference would wait for ever.
        """
        if self.state_client is None or now - self.shared_checked_at < STATE_TIMEOUT:
            return
        self.shared_checked_at = now
        name = self.state_client.service_name
        servers = self.count_services(name)
        if servers == 0:
            self.missing_since = self.missing_since or now
            if now - self.missing_since >= MISSING_GRACE:
                self.get_logger().warning(
                    f'start_with names {self.start_with_node}, but no node serves {name} after '
                    f'{now - self.missing_since:.0f} s: the reference waits until that node is '
                    f"active (start_with resolves in this node's namespace, "
                    f'{self.get_namespace()})', throttle_duration_sec=10.0)
        else:
            self.missing_since = None
        if servers > 1:
            self.get_logger().warning(
                f'{servers} servers of {name} in this domain: the reference starts on the '
                'first active answer (another stack in this ROS domain?)',
                throttle_duration_sec=10.0)

    def _on_tick(self) -> None:
        now_ns = self.get_clock().now().nanoseconds
        if self.profile_pending and self._ready_to_start():
            self.start_ns = now_ns
            self.get_logger().info('realtime: the reference starts now (t = 0)')
            self._start_profile(now_ns)
        self._publish_at(now_ns)  # first: nothing else may delay the sample
        self._apply_planned()
        self._judge_goals(now_ns)

    def destroy_node(self) -> None:
        """Stop the planning worker, then the node."""
        if self._worker is not None:
            self._jobs.put(None)
            self._worker.join(timeout=2.0)
        super().destroy_node()


def main(args: Sequence[str] | None = None) -> int:
    """Run the reference_generator node."""
    return run_node(ReferenceGenerator, args)
