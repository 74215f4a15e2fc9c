"""The warnings of an inspection: what the data, the loop and the nodes say went wrong.

Each is one line for a robot owner: what was seen, and what to check.
"""

from __future__ import annotations

import numpy as np

from ...core.controller.drops import drop_hint
from ...core.sim.pure import SimResult
from ..reader import RunData, TopicNames
from .health import LockstepHealth

__all__ = ['controller_warnings', 'motion_warnings', 'run_warnings']


def controller_warnings(run: RunData, names: TopicNames) -> list[str]:
    """Say what the controller dropped and when it stopped the robot, from its reports."""
    out = []
    for key, n in run.controller.dropped_by_reason.items():
        topic, _, reason = key.partition(':')
        if n and topic == 'odom':
            out.append(f'the controller dropped {n} {names.odom} messages: '
                       f'{drop_hint(reason)}')
    for stamp, message in run.controller_errors:
        if stamp < run.t0_ns:
            continue  # before tracking: waiting for the first odometry after activation
        out.append(f'the controller reported ERROR at t = {(stamp - run.t0_ns) * 1e-9:.2f} s: '
                   f'{message}')
    return out


def motion_warnings(r: SimResult, names: TopicNames) -> list[str]:
    """Say when the commands did not drive the robot: all zero, or the robot did not move."""
    if len(r.t) < 2:
        return []
    commanded = float(np.sum(np.abs(r.v[:-1]) * np.diff(r.t)))  # distance commanded (m)
    moved = float(np.sum(np.hypot(np.diff(r.x), np.diff(r.y))))
    if not np.any(r.v) and not np.any(r.omega):
        return [f'every command on {names.cmd_vel} was zero: the robot was not driven '
                '(was its odometry dropped, or stale? see above)']
    if commanded > 0.5 and moved < 0.05 * commanded:
        return [f'the robot moved {moved:.3f} m while commanded {commanded:.3f} m: does the '
                f'base receive {names.cmd_vel} (its type, its remap)?']
    return []


def run_warnings(run: RunData, names: TopicNames, mode: str | None,
                 lockstep: LockstepHealth | None) -> list[str]:
    """Return the warnings about the run's data, its loop and what the nodes reported."""
    warnings = []
    if lockstep is not None and lockstep.expected_samples > lockstep.distinct_odom_stamps:
        expected, distinct = lockstep.expected_samples, lockstep.distinct_odom_stamps
        warnings.append(f'lockstep: {expected - distinct} of {expected} steps missing '
                        'from the odometry')
    cmd_stats = run.topics.get(names.cmd_vel)
    if cmd_stats is None or cmd_stats.count == 0:
        warnings.append(f"no {names.cmd_vel} messages: v and omega are the law's, recomputed")
    if names.reference_accel not in run.topics:
        warnings.append(f"no {names.reference_accel}: alpha' without the reference "
                        'accelerations (e, mu, alpha, D are unaffected)')
    if run.missing_reference:
        warnings.append(f'{run.missing_reference} odometry samples inside the trajectory had '
                        'no reference at their stamp and were skipped')
    for name, message in run.node_warnings.items():
        warnings.append(f'{name}: {message}')
    end = run.end
    if end is not None and end.odom_after and end.stop_ns is None \
            and end.stopped_before_end_ns is None:
        warnings.append(f'no zero command after the reference ended; the robot moved '
                        f'{end.moved:.3f} m after it (odometry)')
    warnings.extend(controller_warnings(run, names))
    if cmd_stats is not None and cmd_stats.count:
        warnings.extend(motion_warnings(run.result, names))
    if run.odom_non_finite:
        warnings.append(f'{run.odom_non_finite} odometry poses were not finite and were '
                        'skipped')
    repeated = run.odom_messages - run.distinct_odom_stamps
    if repeated and mode != 'lockstep':  # in lockstep a repeat is a re-sent step
        warnings.append(f'{repeated} of {run.odom_messages} odometry messages repeat an '
                        'earlier stamp and were skipped (is the odometry stamped per message?)')
    warnings.extend(run.warnings)
    warnings.extend(f'{g.message or f"goal {g.id} missed"}' for g in run.goals
                    if g.outcome == 'missed')
    return warnings
