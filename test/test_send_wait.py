"""`unicycle-tracking send --wait`: the goal's outcome and the exit status, on real DDS.

A fake reference generator (a node of this test, one per namespace) answers each trajectory
as core.trajectory.goals' vocabulary says the real one does, with the outcome its namespace names:
statuses on the latched reference_trajectory/status with `received`, `goal_id`,
`goal_event` and `goals`. Some of its scripts lose a status the way the latched topic (one
status kept) can: send must read the outcome from the `goals` list of a later one. Every
`send` runs as its own process, all at once (one namespace each); each must exit with the
status the documentation gives its outcome and print the generator's report.
"""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys
import time
from typing import Any

import pytest

pytest.importorskip('rclpy')

import rclpy  # noqa: E402
from diagnostic_msgs.msg import DiagnosticStatus, KeyValue  # noqa: E402
from trajectory_msgs.msg import MultiDOFJointTrajectory  # noqa: E402

from unicycle_tracking.ros.qos import CONTROL_QOS, LATCHED_QOS  # noqa: E402
from unicycle_tracking.ros.runner import NodeStack, private_context  # noqa: E402
from unicycle_tracking.tools.send import EXIT_CODES, EXIT_NO_OUTCOME  # noqa: E402

pytestmark = pytest.mark.ros

DECIDE_AFTER = 0.3  # s after the answer
PRIOR = 4  # trajectories each fake generator has received before (goals 1..4 decided)
# --timeout of the send that gets no outcome: it also bounds the wait for the generator and
# its answer, with nine sends starting at once on a loaded machine (beside a chaos soak, a
# loaded host took more than 6 s to answer).
SILENT_TIMEOUT = 20


def command() -> list[str]:
    exe = shutil.which('unicycle-tracking')
    return [exe] if exe else [sys.executable, '-m', 'unicycle_tracking.cli']


class FakeGenerator:
    """Answers like the reference generator, with the scripted outcome; statuses latched."""

    def __init__(self, ctx: Any, namespace: str, script: str) -> None:
        self.script = script
        self.node = rclpy.create_node('reference_generator', namespace=f'/{namespace}',
                                      context=ctx)
        self.pub = self.node.create_publisher(DiagnosticStatus, 'reference_trajectory/status',
                                              LATCHED_QOS)
        self.node.create_subscription(MultiDOFJointTrajectory, 'reference_trajectory',
                                      self._on_trajectory, CONTROL_QOS)
        self.received = PRIOR
        self.copies = 0  # trajectories that reached this node, answered or not
        self.states = {k: 'succeeded' for k in range(1, PRIOR + 1)}
        self.due: list[tuple[float, list[tuple[int, str, str]]]] = []
        self._publish(0, '', 'no trajectory received' if not PRIOR else 'goal 4 succeeded')

    def _publish(self, goal_id: int, event: str, message: str, **extra: str) -> None:
        values = {'received': str(self.received), 'goal_id': str(goal_id), 'goal_event': event,
                  'goals': ' '.join(f'{k}:{v}' for k, v in sorted(self.states.items())),
                  'end_ns': str(self.node.get_clock().now().nanoseconds + 200_000_000),
                  **extra}
        if self.script == 'legacy':  # a generator from before goals: no goal keys
            values = {'received': values['received'], 'end_ns': values['end_ns']}
        self.pub.publish(DiagnosticStatus(
            level=DiagnosticStatus.OK, name='reference_generator: trajectory', message=message,
            hardware_id='unicycle_tracking',
            values=[KeyValue(key=k, value=v) for k, v in values.items()]))

    def _on_trajectory(self, msg: MultiDOFJointTrajectory) -> None:
        self.copies += 1
        if self.script == 'lost_first' and self.copies == 1:
            return  # as if lost: a volatile reader that matched late never sees it
        self.received += 1
        n = self.received
        if self.script == 'refused':
            self.states[n] = 'refused'
            self._publish(n, 'refused', f'refused MultiDOFJointTrajectory {n}: a scripted '
                                        'refusal')
            return
        self.states[n] = 'active'
        if self.script == 'replaced':
            # The burst of a real acceptance that replaces a goal: the older goal's event
            # first (its status already counts ours), then ours.
            self.states[n - 1] = 'replaced'
            self._publish(n - 1, 'replaced', f'goal {n - 1} replaced: by goal {n}')
        self._publish(n, 'accepted', f'accepted MultiDOFJointTrajectory {n}: '
                                     f'{len(msg.points)} points')
        if self.script not in ('silent', 'legacy'):
            outcome = 'succeeded' if self.script == 'lost_first' else self.script
            self.due.append((time.monotonic() + DECIDE_AFTER, [(n, outcome, '')]))

    def step(self) -> None:
        """Publish the decisions that are due."""
        now = time.monotonic()
        for item in [d for d in self.due if d[0] <= now]:
            self.due.remove(item)
            for n, outcome, _ in item[1]:
                self.states[n] = 'stopped' if outcome == 'lost_stopped' else outcome
                if outcome == 'lost_stopped':
                    # Goal n's own 'stopped' status was overwritten: only the status of the
                    # empty trajectory that stopped it (no goal itself) comes.
                    self.received += 1
                    self.states[self.received] = 'succeeded'  # an empty one succeeds at once
                    self._publish(self.received, 'succeeded',
                                  f'accepted MultiDOFJointTrajectory {self.received}: empty: '
                                  'the reference ends now')
                    continue
                report = {'succeeded': f'goal {n} succeeded: 0.003 m and 0.010 rad from its '
                                       'final pose',
                          'missed': f'goal {n} missed: 0.034 m and 0.052 rad from its final '
                                    'pose 1 s after its end',
                          'replaced': f'goal {n} replaced: by goal {n + 1}'}[outcome]
                self._publish(n, outcome, report, goal_error_xy='0.034',
                              goal_error_yaw='0.052')


# namespace, --wait, the exit status, the last line of stdout (or stderr); the namespace is
# the fake generator's script, but for 'nowait' (a 'missed' one)
CASES = [
    ('succeeded', True, EXIT_CODES['succeeded'],
     f'goal {PRIOR + 1} succeeded: 0.003 m and 0.010 rad from its final pose'),
    # The first copy is lost: send publishes again after RESEND_PERIOD without an answer.
    ('lost_first', True, EXIT_CODES['succeeded'],
     f'goal {PRIOR + 1} succeeded: 0.003 m and 0.010 rad from its final pose'),
    ('missed', True, EXIT_CODES['missed'],
     f'goal {PRIOR + 1} missed: 0.034 m and 0.052 rad from its final pose 1 s after its end'),
    ('replaced', True, EXIT_CODES['replaced'], f'goal {PRIOR + 1} replaced: by goal {PRIOR + 2}'),
    ('lost_stopped', True, EXIT_CODES['stopped'],
     f"goal {PRIOR + 1} stopped (read from the generator's goal list: its report was "
     'overwritten by a later status)'),
    ('refused', True, EXIT_CODES['refused'],
     f'error: the reference generator refused MultiDOFJointTrajectory {PRIOR + 1}: a scripted '
     'refusal'),
    ('silent', True, EXIT_NO_OUTCOME,
     f'error: goal {PRIOR + 1}: no outcome within {SILENT_TIMEOUT:g} s after the end of its '
     'trajectory (is the '
     'reference generator still running?)'),
    ('legacy', True, 2, 'error: the reference generator does not report goal outcomes (its '
                        'status has no `goals`): --wait needs a newer generator'),
    ('nowait', False, 0, f'goal id: {PRIOR + 1}'),  # without --wait: the answer only
]


@pytest.mark.serial  # realtime goals, each outcome within its deadline
def test_send_wait_exits_with_the_goals_outcome(tmp_path: Path) -> None:
    assert (EXIT_CODES, EXIT_NO_OUTCOME) == (
        {'succeeded': 0, 'refused': 2, 'missed': 3, 'replaced': 4, 'stopped': 5}, 6)
    line = tmp_path / 'line.csv'
    line.write_text('t,x,y,theta,v,omega\n0,0,0,0,0.5,0\n1,0.5,0,0,0.5,0\n2,1.0,0,0,0.5,0\n')
    with private_context() as ctx:
        fakes = {ns: FakeGenerator(ctx, ns, 'missed' if ns == 'nowait' else ns)
                 for ns, *_ in CASES}
        stack = NodeStack(ctx, [f.node for f in fakes.values()])
        procs = []
        started = time.monotonic()
        try:
            for namespace, wait, _, _ in CASES:
                args = [*command(), 'send', str(line), '--namespace', namespace,
                        '--timeout', str(SILENT_TIMEOUT if namespace == 'silent' else 30)]
                if wait:
                    args.append('--wait')
                procs.append(subprocess.Popen(args, stdout=subprocess.PIPE,
                                              stderr=subprocess.PIPE, text=True,
                                              env=os.environ.copy()))

            finished: dict[int, float] = {}

            def done() -> bool:
                for fake in fakes.values():
                    fake.step()
                for i, p in enumerate(procs):
                    if p.poll() is not None:
                        finished.setdefault(i, time.monotonic() - started)
                return len(finished) == len(procs)

            assert stack.spin_until(done, 60.0), 'a send did not finish'
            elapsed = time.monotonic() - started
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
            stack.close()
    for (script, wait, status, last), proc in zip(CASES, procs):
        out, err = proc.communicate()
        text = err if status in (2, EXIT_NO_OUTCOME) else out
        assert proc.returncode == status, (script, wait, out, err)
        assert text.strip().splitlines()[-1] == last, (script, out, err)
        if status != 2 or script == 'legacy':
            assert f'goal id: {PRIOR + 1}' in out, (script, out)
    assert fakes['lost_first'].copies >= 2  # unanswered, it was published again
    print(f'{len(procs)} sends in {elapsed:.1f} s: ' + ', '.join(
        f'{c[0]} {finished[i]:.1f} s' for i, c in enumerate(CASES)))
