"""`unicycle-tracking send FILE`: publish a trajectory file to a running reference generator.

The file (core.trajectory.files) becomes a trajectory_msgs/MultiDOFJointTrajectory on
`reference_trajectory` (pose, twist and, from a YAML profile, accelerations per point), or
with as_path a nav_msgs/Path on `reference_trajectory/path` (stamped poses; untimed=True
leaves the stamps zero, so the generator times it by trajectory.v_max and accel_max). Its
stamp is zero ("now", when the generator receives it) or now + delay. `send` waits for the
generator to subscribe, publishes, and waits for its answer on the latched
`reference_trajectory/status`: the `received` count goes up, with "accepted ..." or
"refused ...: reason". ROS_DOMAIN_ID must be the stack's (`run` prints it).

Each trajectory received is a goal (core.trajectory.goals) whose id is the generator's `received`
count. With wait=True (`send --wait`) send then follows the same latched status until that goal
has its outcome: the status reporting the event (`goal_id`, `goal_event`), or, if that one was
overwritten before it arrived (the topic keeps one status), the `goals` summary every status
carries. The exit statuses of `send` (EXIT_CODES): 0 accepted (without --wait) or
succeeded, 2 refused or an error (as before --wait existed; argparse's usage errors are 2
too), 3 missed, 4 replaced, 5 stopped, 6 no outcome within --timeout after the trajectory's
end. An empty trajectory (--stop) is a goal too: it succeeds at once (the reference ends).
"""

from __future__ import annotations

from dataclasses import dataclass
import os
import time
from typing import Any, Callable, Mapping

from ..core.trajectory.files import Samples
from ..core.trajectory.goals import OUTCOMES, goal_key, parse_goals
from . import ToolError

__all__ = ['EXIT_CODES', 'EXIT_ERROR', 'EXIT_NO_OUTCOME', 'GoalWatch', 'SendResult',
           'send_samples']

EXIT_ERROR = 2  # the CLI's exit status for every error, and for a refused trajectory
EXIT_CODES = {'succeeded': 0, 'refused': EXIT_ERROR, 'missed': 3, 'replaced': 4, 'stopped': 5}
EXIT_NO_OUTCOME = 6
# After the answer, at least this long (s) for the other readers (the recorder) to
# acknowledge the trajectory before this process (and its writer) goes away: a reader that
# matched this writer late gets it repaired at the writer's next heartbeat (3 s in Fast DDS);
# leaving before would take it from the bag (measured: 1 of 4 recorded with 0.5 s); the
# wait may end unacknowledged (measured up to this bound), harmlessly once delivered.
ACK_MIN = 3.5
# Seconds at most to wait for the run's recorder to subscribe to the trajectory topic.
RECORDER_WAIT = 3.0
# Seconds to wait for the answer after our goal's own outcome came first.
ANSWER_AFTER_EVENT = 0.3
# Without an answer after this long (s), the same bytes are published again. The generator's
# reader is volatile, and a volatile reader that matches this writer after the writer matched
# it never gets the sample (Fast DDS, eProsima/Fast-DDS#2641; seen here 2 times in 3 full
# runs of test_bringup). The generator takes a copy within its DUPLICATE_WINDOW (10 s) as a
# re-delivery: it answers it again and starts no new goal.
RESEND_PERIOD = 2.0


@dataclass(frozen=True)
class SendResult:
    """The generator's answer, the goal's id and, when waited for, its outcome.

    outcome is one of core.trajectory.goals.OUTCOMES, or None (not waited for; or no outcome in
    time: then outcome_message says so); outcome_message is the generator's one-line report.
    """

    accepted: bool
    message: str
    goal_id: int | None = None
    outcome: str | None = None
    outcome_message: str = ''
    end_ns: int | None = None  # where the reference ends after this answer (its clock)


def _values(status: Any) -> dict[str, str]:
    return {kv.key: kv.value for kv in status.values}


def _int(text: str | None) -> int:
    return int(text) if text is not None and text.isdigit() else -1


def _received(status: Any) -> int:
    return _int(_values(status).get('received'))


class GoalWatch:
    """Reads the generator's statuses, in order, for the answer to our trajectory and its fate.

    before: the `received` count before we published; our goal's id is the first past it.
    The generator publishes, for each trajectory, the events of the goals it cuts (older
    ids), then, for an empty trajectory, its own goal's (it succeeds at once), and its answer
    last: `goal_event` accepted or refused (or, empty, succeeded) with our `goal_id` and the
    message "accepted ..." or "refused ...". A generator without goals (no `goal_event`)
    answers with the first status whose count went past before. If our answer was
    overwritten (the latched topic keeps one status), a newer goal's event tells (our id is
    then before + 1, its state read from `goals`), or our goal's own outcome does. ROS-free:
    feed it (message, values), in the order received.
    """

    def __init__(self, before: int, key: str = '') -> None:
        self.before = before
        self.key = key  # our message's goal_key (generator: crc32 of its bytes), '' unknown
        self.goal_id: int | None = None
        self.accepted: bool | None = None
        self.message = ''
        self.end_ns: int | None = None
        self.has_goals = False  # the generator reports goals (its statuses have `goals`)
        self.outcome: str | None = None
        self.outcome_message = ''

    @property
    def answered(self) -> bool:
        """Whether the generator's answer to our trajectory is known."""
        return self.accepted is not None

    def feed(self, message: str, values: Mapping[str, str]) -> None:
        """Take the next status (its message and its values)."""
        received = _int(values.get('received'))
        if received <= self.before:
            key = values.get('goal_key', '')
            event = values.get('goal_event')
            if not self.answered and self.key and key == self.key and (
                    event in ('accepted', 'refused')
                    or message.startswith(('accepted', 'refused'))):
                # An old answer to our very bytes, published again after we sent them: the
                # generator took ours for a re-delivery of an identical trajectory it had
                # already answered (a second stop, say), and made no new goal of it.
                self._answer(_int(values.get('goal_id')), event != 'refused'
                             and not message.startswith('refused'),
                             f'{message} (an identical trajectory was already received: '
                             'answered again, no new goal)', values.get('end_ns', ''))
                if event in OUTCOMES:  # an empty trajectory's answer carries its outcome
                    self.outcome, self.outcome_message = event, self.message
            return  # before ours: the latched status we found, or an old one again
        self.has_goals = self.has_goals or 'goals' in values
        event, event_id = values.get('goal_event'), _int(values.get('goal_id'))
        goals = parse_goals(values.get('goals', ''))
        end = values.get('end_ns', '')
        key = values.get('goal_key', '')
        if not self.answered and self.key and key:
            # The generator names each event's trajectory by its bytes: no guessing by the
            # count (another client may have sent one at the same time).
            if key != self.key:
                return
            if event in ('accepted', 'refused') or message.startswith(('accepted', 'refused')):
                self._answer(event_id, event != 'refused' and not message.startswith(
                    'refused'), message, end)
            elif event in OUTCOMES:
                self.goal_id = event_id  # our own outcome, before the answer
                self.end_ns = int(end) if end.lstrip('-').isdigit() else None
            # then its outcome, below (an empty trajectory's answer carries it)
        elif not self.answered:
            ours = self.before + 1
            if event is None:  # a generator without goals: the status is the answer
                self._answer(received, message.startswith('accepted'), message, end)
            elif not event:  # a status about no goal: the answer (no goal event to say)
                self._answer(received, not message.startswith('refused'), message, end)
            elif event_id > self.before and (event in ('accepted', 'refused') or (
                    event in OUTCOMES and message.startswith(('accepted', 'refused')))):
                self._answer(event_id, event != 'refused', message, end)
            elif event_id > ours and ours in goals:  # a newer goal's: ours was overwritten
                said = 'refused' if goals[ours] == 'refused' else 'accepted'
                self._answer(ours, said == 'accepted', f"goal {ours} {said} (the generator's "
                             'own answer was overwritten by a later status)', end)
            elif event_id == ours and event in OUTCOMES:
                self.goal_id = ours  # our own outcome, before the answer (or it was lost)
                self.end_ns = int(end) if end.lstrip('-').isdigit() else None
            else:
                return
        if self.outcome is not None or self.goal_id is None:
            return
        if event in OUTCOMES and event_id == self.goal_id:
            self.outcome, self.outcome_message = event, message
        elif goals.get(self.goal_id) in OUTCOMES:
            self.outcome = goals[self.goal_id]
            self.outcome_message = (f'goal {self.goal_id} {self.outcome} (read from the '
                                    "generator's goal list: its report was overwritten by a "
                                    'later status)')

    def settle(self) -> None:
        """Take our goal's outcome as the answer, when the answer itself never came."""
        if not self.answered and self.outcome is not None:
            self.accepted = self.outcome != 'refused'
            self.message = f'{self.outcome_message} (the answer itself was overwritten)'

    def _answer(self, goal_id: int, accepted: bool, message: str, end: str) -> None:
        self.goal_id, self.accepted, self.message = goal_id, accepted, message
        self.end_ns = int(end) if end.lstrip('-').isdigit() else None


def send_samples(samples: Samples, *, frame_id: str = 'odom', as_path: bool = False,
                 untimed: bool = False, delay: float | None = None, at: float | None = None,
                 empty: bool = False, namespace: str = '', timeout: float = 20.0,
                 wait: bool = False, on_answer: Callable[[SendResult], None] | None = None
                 ) -> SendResult:
    """Publish samples (or, with empty, an empty trajectory) and return the generator's answer.

    The trajectory starts on receipt (stamp zero), `delay` s after now, or at `at` (s, on
    the stack's clock). With wait, after calling on_answer (if given) with the answer, wait
    for the goal's outcome until `timeout` s after the later of the answer and the end of the
    reference the answer announces (`end_ns`, on this host's clock); without one in time the
    result's outcome is None.

    Raises ToolError when no generator subscribes or answers within timeout (s), or, with
    wait, when the generator does not report goals.
    """
    import rclpy
    from diagnostic_msgs.msg import DiagnosticStatus
    from nav_msgs.msg import Path
    from rclpy.context import Context
    from rclpy.duration import Duration
    from rclpy.experimental import EventsExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from trajectory_msgs.msg import MultiDOFJointTrajectory

    from ..ros.qos import CONTROL_QOS, LATCHED_QOS

    prefix = namespace.rstrip('/') + '/' if namespace else ''
    topic = f'{prefix}reference_trajectory' + ('/path' if as_path else '')
    domain = os.environ.get('ROS_DOMAIN_ID', '0')
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(domain))
    try:
        node = rclpy.create_node('unicycle_tracking_send', context=ctx)
        executor = EventsExecutor(context=ctx)
        executor.add_node(node)
        statuses: list[Any] = []
        node.create_subscription(DiagnosticStatus, f'{prefix}reference_trajectory/status',
                                 statuses.append, LATCHED_QOS)
        # Transient local: a reader that matches this writer after the trajectory went out (the
        # recorder subscribes once it sees this publisher) still gets it, as long as this
        # process is up; a volatile one acknowledges it unseen. A late reader gets every copy
        # published (RESEND_PERIOD); with depth 1, the recorder lost one trajectory in 2 of 3
        # bring-up tests, so the history keeps them all.
        publisher = node.create_publisher(
            Path if as_path else MultiDOFJointTrajectory, topic,
            QoSProfile(depth=CONTROL_QOS.depth, reliability=CONTROL_QOS.reliability,
                       durability=DurabilityPolicy.TRANSIENT_LOCAL))

        def spin_until(done: Any, deadline: float, what: str) -> bool:
            while not done():
                left = deadline - time.monotonic()
                if left <= 0:
                    if not what:
                        return False
                    raise ToolError(f'{what} within {timeout:g} s (is the stack running, with '
                                    f'ROS_DOMAIN_ID={domain}?)')
                executor.spin_once(timeout_sec=min(left, 0.05))
            return True

        deadline = time.monotonic() + timeout
        spin_until(lambda: publisher.get_subscription_count() > 0 and bool(statuses),
                   deadline, f'no reference generator subscribed to {publisher.topic_name}')
        # The run's recorder subscribes to a topic once it sees a publisher (this one): wait
        # for it too, or the trajectory is not in the bag (the first one of a session).
        def recorded() -> bool:
            infos = node.get_subscriptions_info_by_topic(publisher.topic_name)
            return ('recorder' not in node.get_node_names()
                    or (any(i.node_name == 'recorder' for i in infos)
                        and publisher.get_subscription_count() >= len(infos)))

        spin_until(recorded, min(deadline, time.monotonic() + RECORDER_WAIT), '')
        from rclpy.serialization import serialize_message

        now_ns = node.get_clock().now().nanoseconds
        start_ns = round(at * 1e9) if at is not None else now_ns + round((delay or 0.0) * 1e9)
        data = serialize_message(_message(samples, frame_id, start_ns,
                                          now=delay is None and at is None, as_path=as_path,
                                          untimed=untimed, empty=empty))
        watch = GoalWatch(_received(statuses[-1]), goal_key(data))
        fed = len(statuses)

        def feed() -> None:
            nonlocal fed
            for status in statuses[fed:]:
                watch.feed(status.message, _values(status))
            fed = len(statuses)

        publisher.publish(data)  # the bytes goal_key names
        sent_at = time.monotonic()

        def answered() -> bool:
            # The answer proves the generator has it; without one, publish it again.
            nonlocal sent_at
            feed()
            if watch.answered or watch.outcome is not None:
                return True
            if time.monotonic() - sent_at >= RESEND_PERIOD:
                publisher.publish(data)
                sent_at = time.monotonic()
            return False

        spin_until(answered, deadline, 'the reference generator did not answer')
        if not watch.answered:
            # Our goal's own event came first (an empty trajectory's): its answer follows
            # in the same burst, unless a later status overwrote it.
            spin_until(lambda: feed() or watch.answered,
                       min(deadline, time.monotonic() + ANSWER_AFTER_EVENT), '')
            watch.settle()
        result = SendResult(bool(watch.accepted), watch.message, watch.goal_id,
                            end_ns=watch.end_ns)
        if on_answer is not None:
            on_answer(result)
        if wait and result.accepted:
            if not watch.has_goals:
                raise ToolError('the reference generator does not report goal outcomes (its '
                                'status has no `goals`): --wait needs a newer generator')
            left = 0.0 if watch.end_ns is None else \
                (watch.end_ns - node.get_clock().now().nanoseconds) * 1e-9
            outcome_deadline = time.monotonic() + max(0.0, left) + timeout
            if spin_until(lambda: feed() or watch.outcome is not None, outcome_deadline, ''):
                result = SendResult(True, watch.message, watch.goal_id, watch.outcome,
                                    watch.outcome_message, watch.end_ns)
            else:
                result = SendResult(True, watch.message, watch.goal_id, None,
                                    f'goal {watch.goal_id}: no outcome within {timeout:g} s '
                                    'after the end of its trajectory (is the reference '
                                    'generator still running?)', watch.end_ns)
        # Every reader has it before the writer goes (the answer only says the generator has).
        publisher.wait_for_all_acked(Duration(seconds=max(ACK_MIN,
                                                          deadline - time.monotonic())))
        node.destroy_node()
        executor.shutdown()
        return result
    finally:
        rclpy.try_shutdown(context=ctx)


def _message(samples: Samples, frame_id: str, start_ns: int, *, now: bool, as_path: bool,
             untimed: bool, empty: bool) -> Any:
    """Return the message; its stamp is zero (now) when `now`, else start_ns.

    A stamped Path carries absolute stamps, so it always starts at start_ns.
    """
    from ..ros.trajectory_msgs import multidof_message, path_message

    stamp_ns = 0 if now else start_ns
    if as_path:
        poses = [] if empty else [
            (0 if untimed else start_ns + round(t * 1e9), x, y, th)
            for t, x, y, th in zip(samples.t, samples.x, samples.y, samples.theta)]
        return path_message(frame_id, stamp_ns, poses)
    if empty:
        return multidof_message(frame_id, stamp_ns, [], [], [], [])
    return multidof_message(frame_id, stamp_ns, samples.t, samples.x, samples.y,
                            samples.theta, samples.v, samples.omega, samples.dv,
                            samples.domega)
