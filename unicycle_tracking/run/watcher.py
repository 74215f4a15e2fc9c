"""The run's own node: waits for the graph, activates the controller, follows progress.

In a bring-up (RunPlan.bringup: trajectory.initial none) `follow` has no end of its own:
`follow_session` prints the generator's trajectory statuses from /diagnostics as they come
and returns only at the session limit (run --duration); Ctrl-C, SIGTERM or a node that exits
end it through `check`, as in any run.

Named `watcher` to keep it apart from core.monitor (the bound monitor of the control law).
Every wait has a steady-clock deadline. In lockstep, `follow` is also a progress watchdog:
when sim time stops advancing for STALL_RETRIES re-send periods of the plant (at least
STALL_MIN seconds), it names the node that did not answer the step (from the controller's
/diagnostics, which carry the stamps it has reached) and raises RunError, so that `run`
stops the stack and exits 1.
"""

from __future__ import annotations

from array import array
import contextlib
import math
import os
import re
import sys
import time
from typing import IO, Any, Callable, Iterator, Mapping, Sequence

import rclpy
from rclpy.context import Context
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy

from ..core.naming import status_name, strip_namespace
from ..core import run_diagnosis
from ..core.run_diagnosis import ControllerStatus, OdomPublisher
from ..core.status_keys import ODOM_STAMP, stamp_value
from ..ros.cdr import CdrError, decode_clock
from .plan import RunError, RunPlan

__all__ = ['GraphWatcher', 'stepping_summary']

READY_TIMEOUT = 60.0
# Realtime: after this long (s) without odometry, run says what it waits for and why.
ODOM_WAIT_REPORT = 3.0
# Lockstep watchdog: sim time stalled for this many lockstep_retry periods, and at least
# STALL_MIN seconds. A loaded machine can pause a healthy run for a second or two, and a
# process stopped for more than about 1 s has its Fast DDS shared-memory port declared dead
# by its peers: the messages queued in it are lost, and the reliable protocol repairs them
# at the writer's next periodic heartbeat, measured 2.2-2.3 s after the process resumed
# (docs/time_and_alignment.md). 5 s covers a 2 s stop and that repair.
STALL_RETRIES = 5
STALL_MIN = 5.0
# Seconds a service call may take before it is asked again (its response may be lost).
CALL_TIMEOUT = 3.0
# The reference generator's status of each received trajectory ('<node>: trajectory').
TRAJECTORY_STATUS = ': trajectory'


@contextlib.contextmanager
def _environment(values: Mapping[str, str], unset: tuple[str, ...] = ()) -> Iterator[None]:
    """Set `values` in os.environ and remove `unset` for the duration, then restore it exactly.

    rcl reads the discovery settings (ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS) from
    the environment when a context is initialised, and rclpy offers no argument for them.
    """
    saved = {key: os.environ.get(key) for key in (*values, *unset)}
    os.environ.update(values)
    for key in unset:
        os.environ.pop(key, None)
    try:
        yield
    finally:
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


def stepping_summary(stamps: Sequence[int], times: Sequence[float]) -> str:
    """Describe how fast lockstep stepped: steps/s overall and in its first and last quarter.

    `stamps` are the new /clock stamps in order and `times` the steady times they arrived.
    The quarters are of the steps (by count), so a slow start shows as a first quarter
    below the rest; bring-up before the first step is not in it.
    """
    steps = len(stamps)
    if steps < 8:
        return f'{steps} steps'

    def rate(first: int, last: int) -> float:
        wall = times[last] - times[first]
        return (last - first) / wall if wall > 0 else math.inf

    quarter = steps // 4
    return (f'{steps} steps in {times[-1] - times[0]:.2f} s of stepping '
            f'({rate(0, steps - 1):.0f} steps/s; first quarter {rate(0, quarter):.0f}, '
            f'last quarter {rate(steps - 1 - quarter, steps - 1):.0f})')


class GraphWatcher:
    """A small rclpy node of the run itself, on its own context and EventsExecutor."""

    def __init__(self, plan: RunPlan) -> None:
        from rosgraph_msgs.msg import Clock

        self.plan = plan
        self.context = Context()
        with _environment(plan.env, plan.unset):
            rclpy.init(context=self.context, domain_id=int(plan.env['ROS_DOMAIN_ID']))
        # In the robot's namespace: its relative names are the stack's (/clock and /diagnostics
        # are the domain's, shared by every robot on it).
        self.namespace = plan.namespace
        self.node = Node('unicycle_tracking_run', namespace=plan.namespace, context=self.context)
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.sim_time = 0.0
        self.clock_ns: int | None = None  # the last /clock stamp (lockstep)
        self.advanced_at: float | None = None  # steady time sim time last advanced
        # The latest /diagnostics status of each node (by status name), with its steady time.
        self.statuses: dict[str, tuple[float, object]] = {}
        # Realtime: the reference's own time, from its first sample (it starts when the
        # controller is active).
        self.reference_start: int | None = None
        self.reference_time = 0.0
        self.reference_seen = 0.0
        if plan.realtime:
            from nav_msgs.msg import Odometry

            self.node.create_subscription(Odometry, 'reference', self._on_reference,
                                          QoSProfile(depth=10), raw=True)
        self.node.create_subscription(
            Clock, '/clock', self._on_clock,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE), raw=True)
        # Lockstep: each new /clock stamp and the steady time it arrived, for steps/s.
        self.step_stamps = array('q')
        self.step_times = array('d')
        from diagnostic_msgs.msg import DiagnosticArray

        self.node.create_subscription(
            DiagnosticArray, '/diagnostics', self._on_diagnostics,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        # Created now, so that they are matched with the controller's services long before
        # they are used (a response to a reader not yet matched is dropped).
        from lifecycle_msgs.srv import ChangeState, GetState

        self.change_state = self.node.create_client(ChangeState,
                                                    'tracking_controller/change_state')
        self.get_state = self.node.create_client(GetState, 'tracking_controller/get_state')
        # With --plant none no plant of ours reports a second cmd_vel publisher: the run does.
        self.own_plant = any(n.name == 'kinematic_plant' for n in plan.nodes)
        self.diag_pub = None if self.own_plant else self.node.create_publisher(
            DiagnosticArray, '/diagnostics',
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        # A bring-up: the generator's trajectory statuses not printed yet (goal accepted, ...).
        self.trajectory_news: list[str] = []
        self.cmd_publishers: list[str] = []
        self.cmd_mismatch: list[tuple[str, str]] = []
        self.cmd_checked = 0.0

    def _on_clock(self, data: bytes) -> None:
        try:
            stamp = decode_clock(data)
        except CdrError:
            return
        if self.clock_ns is None or stamp > self.clock_ns:
            self.advanced_at = time.monotonic()
            self.step_stamps.append(stamp)
            self.step_times.append(self.advanced_at)
        self.clock_ns = stamp
        self.sim_time = stamp * 1e-9

    def _on_diagnostics(self, msg: object) -> None:
        now = time.monotonic()
        for status in msg.status:  # type: ignore[attr-defined]
            # This robot's statuses only, by their name in the root namespace.
            name = strip_namespace(status.name, self.namespace)
            if name is None:
                continue
            self.statuses[name] = (now, status)
            if self.plan.bringup and name.endswith(TRAJECTORY_STATUS) \
                    and status.hardware_id == 'unicycle_tracking':
                self.trajectory_news.append(status.message)

    def _on_reference(self, data: bytes) -> None:
        from ..ros.cdr import CdrError, OdometryCodec

        try:
            stamp = OdometryCodec.decode(data)[0]
        except CdrError:
            return
        if self.reference_start is None:
            self.reference_start = stamp
        self.reference_time = (stamp - self.reference_start) * 1e-9
        self.reference_seen = time.monotonic()

    def spin(self, seconds: float) -> None:
        """Process events for up to `seconds`."""
        deadline = time.monotonic() + seconds
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def wait_ready(self, names: list[str], check: Callable[[], None]) -> None:
        """Wait until every named node is in the graph and the recorder has subscribed."""
        deadline = time.monotonic() + READY_TIMEOUT
        while True:
            check()
            present = {name for name, namespace in self.node.get_node_names_and_namespaces()
                       if namespace == self.namespace}
            missing = [n for n in names if n not in present]
            if not missing and self._recorder_ready(names):
                return
            if time.monotonic() > deadline:
                raise RunError(f'nodes not up after {READY_TIMEOUT:g} s: {", ".join(missing)}')
            self.spin(0.05)

    def _recorder_ready(self, names: list[str]) -> bool:
        """Whether the recorder subscribes to every topic our running nodes publish."""
        if 'recorder' not in names:
            return True
        ours = {'reference_generator', 'tracking_controller'}
        for topic, _ in self.node.get_topic_names_and_types():
            if topic in ('/rosout', '/parameter_events') or topic.endswith('transition_event'):
                continue
            publishers = {i.node_name for i in self.node.get_publishers_info_by_topic(topic)
                          if i.node_namespace == self.namespace}
            if publishers & ours:
                subs = {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)
                        if i.node_namespace == self.namespace}
                if 'recorder' not in subs:
                    return False
        return True

    def activate_controller(self, check: Callable[[], None]) -> None:
        """Configure and activate /tracking_controller through its lifecycle services.

        A service response can be lost: the server sends it only if its response writer has
        matched this client's reader within 100 ms (rmw_fastrtps), which a loaded machine
        can miss. So every call has a short deadline, and the next step is chosen from the
        controller's state as `get_state` reports it (asked again until it answers): a
        transition is requested only from the state it starts from, never twice.
        """
        from lifecycle_msgs.msg import State, Transition
        from lifecycle_msgs.srv import ChangeState, GetState

        steps = {State.PRIMARY_STATE_UNCONFIGURED: (Transition.TRANSITION_CONFIGURE,
                                                    'configure'),
                 State.PRIMARY_STATE_INACTIVE: (Transition.TRANSITION_ACTIVATE, 'activate')}
        deadline = time.monotonic() + READY_TIMEOUT
        while True:
            check()
            if time.monotonic() > deadline:
                raise RunError(f'tracking_controller: not active after {READY_TIMEOUT:g} s '
                               '(its lifecycle services did not answer)')
            if not (self.get_state.service_is_ready()
                    and self.change_state.service_is_ready()):
                self.spin(0.05)
                continue
            state = self._call(self.get_state, GetState.Request(), check)
            if state is None:
                continue  # no answer: ask again
            current = state.current_state
            if current.id == State.PRIMARY_STATE_ACTIVE:
                return
            if current.id not in steps:
                raise RunError(f'tracking_controller is {current.label or current.id}: '
                               'it cannot be activated')
            transition, label = steps[current.id]
            result = self._call(self.change_state,
                                ChangeState.Request(transition=Transition(id=transition)), check)
            if result is not None and not result.success:
                raise RunError(f'tracking_controller refused lifecycle transition {label}')

    def _call(self, client: Any, request: Any, check: Callable[[], None]) -> Any:
        """Call a service; return its response, or None if none came within CALL_TIMEOUT."""
        future = client.call_async(request)
        deadline = time.monotonic() + CALL_TIMEOUT
        while not future.done():
            check()
            if time.monotonic() > deadline:
                client.remove_pending_request(future)
                return None
            self.spin(0.05)
        return future.result()

    def odometry_problem(self) -> str:
        """Say why the controller has no odometry yet (core.run_diagnosis.odometry_problem).

        From the graph's publishers of the odometry topic and their QoS, and the drop counts
        of the controller's last /diagnostics.
        """
        topic = self.plan.odom_topic
        publishers = [OdomPublisher(f'{i.node_namespace.rstrip("/")}/{i.node_name}',
                                    i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT)
                      for i in self.node.get_publishers_info_by_topic(topic)]
        controller = self._controller_status()
        return run_diagnosis.odometry_problem(
            topic, publishers, None if controller is None else controller[1])

    def wait_odometry(self, names: list[str], check: Callable[[], None],
                      out: IO[str] | None = None) -> None:
        """Realtime: wait until odometry flows and the controller and the recorder hear it.

        Then the reference, which starts when the controller is active, has odometry from
        its first sample on. The controller shows it in its /diagnostics (odom_stamp), the
        recorder in its ~/status (the count of the odometry topic).
        """
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry

        topic = self.plan.odom_topic
        heard: list[bool] = []
        odom_sub = self.node.create_subscription(
            Odometry, topic, lambda _: heard.append(True) if not heard else None,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE), raw=True)
        status_sub = self.node.create_subscription(
            DiagnosticArray, 'recorder/status', self._on_diagnostics,
            QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE))
        started = time.monotonic()
        deadline = started + READY_TIMEOUT
        said = ''
        try:
            while True:
                check()
                missing = []
                if not heard:
                    missing.append(f'odometry on {topic}')
                controller = self._controller_status()
                if controller is None or stamp_value(controller[1].get(ODOM_STAMP)) < 0:
                    missing.append(f'tracking_controller to receive {topic}')
                if 'recorder' in names and self._recorded(topic) <= 0:
                    missing.append(f'the recorder to record {topic}')
                if not missing:
                    return
                now = time.monotonic()
                if now > deadline:
                    problem = self.odometry_problem()
                    raise RunError(f'no odometry start-up within {READY_TIMEOUT:g} s: waited '
                                   f'for {", ".join(missing)}'
                                   + (f'; {problem}' if problem else ''))
                if out is not None and now - started > ODOM_WAIT_REPORT:
                    # Say what is awaited, and why if the graph or the counts tell, once
                    # per change: the wait can last READY_TIMEOUT.
                    problem = self.odometry_problem()
                    line = f'waiting for {", ".join(missing)}' \
                        + (f': {problem}' if problem else '')
                    kind = re.sub(r'\d+', '', line)  # not again for a count that grew
                    if kind != said:
                        print(line, file=out, flush=True)
                        said = kind
                self.spin(0.05)
        finally:
            self.node.destroy_subscription(odom_sub)
            self.node.destroy_subscription(status_sub)

    def _recorded(self, topic: str) -> int:
        """Return how many `topic` messages the recorder reported recorded (-1: no status)."""
        for name, (_, status) in self.statuses.items():
            if name.startswith('recorder'):
                for kv in status.values:  # type: ignore[attr-defined]
                    if kv.key == f'count {topic}':
                        return stamp_value(kv.value)
                return 0
        return -1

    def check_cmd_vel(self, out: IO[str]) -> None:
        """Warn (once per change) when cmd_vel has more than the controller as publisher.

        And when a subscriber takes another type than the controller publishes (a base that
        expects a Twist, the controller publishing TwistStamped): DDS never connects the
        two, so that base gets no command at all.
        """
        topic = self.plan.cmd_vel_topic
        infos = self.node.get_publishers_info_by_topic(topic)
        names = sorted(f'{i.node_namespace.rstrip("/")}/{i.node_name}' for i in infos)
        if len(names) > 1 and names != self.cmd_publishers:
            print(f'warning: {len(names)} publishers on {topic}: {", ".join(names)} (only '
                  'the controller should command the robot)', file=out, flush=True)
        self.cmd_publishers = names
        ours = {i.topic_type for i in infos if i.node_name == 'tracking_controller'
                and i.node_namespace == self.namespace}
        if len(ours) == 1:
            (published,) = ours
            other = sorted({(i.topic_type, f'{i.node_namespace.rstrip("/")}/{i.node_name}')
                            for i in self.node.get_subscriptions_info_by_topic(topic)
                            if i.topic_type != published})
            if other and other != self.cmd_mismatch:
                flag = 'twist' if published.endswith('/TwistStamped') else 'twist_stamped'
                print(f'warning: {topic}: ' + ', '.join(f'{n} subscribes {t}' for t, n in other)
                      + f', but the controller publishes {published}: they never connect, so '
                      f'{"that node gets" if len(other) == 1 else "those get"} no command '
                      f'(run with --cmd-vel-type {flag})', file=out, flush=True)
            self.cmd_mismatch = other
        if self.diag_pub is not None:
            from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

            level = DiagnosticStatus.WARN if len(names) > 1 else DiagnosticStatus.OK
            msg = DiagnosticArray()
            msg.header.stamp = self.node.get_clock().now().to_msg()
            msg.status = [DiagnosticStatus(
                level=level, name=status_name(self.namespace, self.node.get_name(), 'cmd_vel'),
                message=f'{len(names)} publisher(s) on {topic}'
                + (f': {", ".join(names)}' if len(names) > 1 else ''),
                hardware_id='unicycle_tracking',
                values=[KeyValue(key='cmd_vel_publishers', value=','.join(names))])]
            self.diag_pub.publish(msg)

    @property
    def stall_timeout(self) -> float:
        """Seconds without a new step after which a lockstep run is stalled."""
        return max(STALL_RETRIES * self.plan.lockstep_retry, STALL_MIN)

    def _controller_status(self) -> tuple[float, dict[str, str], str] | None:
        """Return the controller's latest bound-monitor status: (age s, values, message)."""
        for name, (seen, status) in self.statuses.items():
            if name.startswith('tracking_controller'):
                values = {kv.key: kv.value for kv in status.values}  # type: ignore[attr-defined]
                return time.monotonic() - seen, values, status.message  # type: ignore
        return None

    def stall_reason(self) -> str:
        """Name the node that did not answer the current lockstep step, and why if known."""
        stalled = time.monotonic() - (self.advanced_at or time.monotonic())
        found = self._controller_status()
        return run_diagnosis.stall_reason(self.clock_ns, stalled,
                                          None if found is None else ControllerStatus(*found))

    def follow(self, check: Callable[[], None], out: IO[str]) -> None:
        """Show progress until the run's duration has passed.

        Lockstep: sim time from /clock. Realtime: the reference's time since its first sample;
        if no reference comes, wall time after a grace of READY_TIMEOUT. A bring-up: see
        follow_session.
        """
        if self.plan.bringup:
            self.follow_session(check, out)
            return
        duration = self.plan.duration
        start = time.monotonic()
        bar = None
        if sys.stderr.isatty():
            from tqdm import tqdm

            bar = tqdm(total=duration, unit='s', unit_scale=False,
                       desc='reference time' if self.plan.realtime else 'sim time',
                       bar_format='{desc}: {n:.2f}/{total:.2f} s |{bar}| {postfix}')
        marks = [0.25, 0.5, 0.75]
        last = 0.0
        while True:
            check()
            self.spin(0.1)
            now = time.monotonic()
            wall = now - start
            if now - self.cmd_checked >= 1.0:
                self.cmd_checked = now
                self.check_cmd_vel(out)
            if not self.plan.realtime:
                if self.advanced_at is None and wall > READY_TIMEOUT:
                    raise RunError(f'kinematic_plant published no step within '
                                   f'{READY_TIMEOUT:g} s (it waits until the controller, the '
                                   'reference generator and the recorder are matched)')
                if self.advanced_at is not None and now - self.advanced_at > \
                        self.stall_timeout and self.sim_time < duration - 1e-9:
                    raise RunError(self.stall_reason())
                t = self.sim_time
            elif self.reference_start is not None or wall > READY_TIMEOUT:
                t = self.reference_time if self.reference_start is not None else wall
            else:
                t = 0.0
            if bar is not None:
                bar.update(max(0.0, min(t, duration) - last))
                bar.set_postfix_str(f'real-time factor {t / wall:.1f}' if wall > 0 else '')
            elif marks and t >= marks[0] * duration:
                print(f'  t = {t:.2f} s of {duration:g} s (real-time factor '
                      f'{t / wall:.1f})', file=out, flush=True)
                marks.pop(0)
            last = max(last, min(t, duration))
            if t >= duration - 1e-9:
                break
            if self.reference_start is not None and time.monotonic() - self.reference_seen > 1.0:
                break  # realtime: the reference has ended (its last sample is just before)
        if bar is not None:
            bar.close()
        self.check_cmd_vel(out)
        # Let the last command and the last messages reach the recorder.
        self.spin(0.3)
        line = f'  done: t = {duration:g} s in {time.monotonic() - start:.2f} s wall'
        if not self.plan.realtime:
            line += f'; {stepping_summary(self.step_stamps, self.step_times)}'
        print(line, file=out, flush=True)

    def follow_session(self, check: Callable[[], None], out: IO[str]) -> None:
        """Follow a bring-up: print each trajectory status until the session limit, if any.

        Whatever the trajectories do (end, an empty one, a pause between them), the session
        goes on: only `check` (Ctrl-C, SIGTERM, a node that exits) or plan.session_limit
        (--duration: seconds since the controller became active) end it.
        """
        limit = self.plan.session_limit
        start = time.monotonic()
        print(f'bring-up: the controller is active; send trajectories to reference_trajectory or '
              f'reference_trajectory/path (unicycle-tracking send FILE, with ROS_DOMAIN_ID='
              f"{self.plan.env['ROS_DOMAIN_ID']}); "
              + ('Ctrl-C ends the session' if limit is None
                 else f'the session ends after {limit:g} s (or at Ctrl-C)'), file=out, flush=True)
        while True:
            check()
            self.spin(0.1)
            now = time.monotonic()
            while self.trajectory_news:
                print(f'  [{now - start:7.1f} s] {self.trajectory_news.pop(0)}', file=out,
                      flush=True)
            if now - self.cmd_checked >= 1.0:
                self.cmd_checked = now
                self.check_cmd_vel(out)
            if limit is not None and now - start >= limit:
                break
        self.check_cmd_vel(out)
        self.spin(0.3)  # the last command and messages reach the recorder
        print(f'  done: the session lasted {time.monotonic() - start:.1f} s (--duration '
              f'{limit:g} s)', file=out, flush=True)

    def close(self) -> None:
        """Destroy the node and shut its context down."""
        self.node.destroy_node()
        self.executor.shutdown()
        rclpy.try_shutdown(context=self.context)
