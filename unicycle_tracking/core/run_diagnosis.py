"""Why a run does not progress: no odometry at start-up, or a lockstep step nobody answered.

Pure functions of what `run`'s watcher has seen (run/watch): the graph's publishers of the
odometry topic, the last /clock stamp, and the controller's last /diagnostics status, whose
values carry its drop counts and the stamps it has reached (core.controller.status_keys). Each
names the node at fault and why, in one line for people.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple, Sequence

from .controller.drops import drop_hint
from .controller.status_keys import (
    COMMAND_STAMP, DROPPED_PREFIX, ODOM_STAMP, REFERENCE_STAMP, drop_counts, parse_drop_key,
    stamp_value)

__all__ = ['DIAGNOSTICS_FRESH', 'ControllerStatus', 'OdomPublisher', 'odometry_problem',
           'stall_reason']

# The controller publishes /diagnostics at 1 Hz: older than this (s), it is not responding.
DIAGNOSTICS_FRESH = 2.5


class ControllerStatus(NamedTuple):
    """The controller's latest bound-monitor status: its age (s), values and message."""

    age: float
    values: Mapping[str, str]
    message: str


class OdomPublisher(NamedTuple):
    """A publisher of the odometry topic: its node's full name and whether it is best effort."""

    name: str
    best_effort: bool


def odometry_problem(topic: str, publishers: Sequence[OdomPublisher],
                     controller: Mapping[str, str] | None) -> str:
    """Say why the controller has no odometry yet, if the graph or its counts tell ('' if not).

    Best-effort publishers only (the controller's reliable subscription never matches them),
    no publisher at all, or odometry the controller received and dropped (`controller`: the
    values of its last /diagnostics status, which count each drop reason; None: none seen).
    """
    if not publishers:
        return f'no node publishes {topic} (the topic name or remap, or the domain?)'
    best_effort = sorted(p.name for p in publishers if p.best_effort)
    if best_effort and len(best_effort) == len(publishers):
        return (f'{topic} is published best effort ({", ".join(best_effort)}); the '
                'controller subscribes reliable and never hears it: relay it with '
                'tools/odom_relay.py (README, "On a real robot")')
    if controller is None:
        return ''
    dropped = sorted((key.reason, n) for key, n in drop_counts(controller, 'odom').items())
    if not dropped:
        return ''
    reasons = '; '.join(f'{n} {drop_hint(reason)}' for reason, n in dropped)
    return f'the controller receives {topic} but drops it: {reasons}'


def stall_reason(clock_ns: int | None, stalled: float, controller: ControllerStatus | None
                 ) -> str:
    """Name the node that did not answer the current lockstep step, and why if known.

    clock_ns: the last /clock stamp (None: no step was ever published); stalled: seconds
    since sim time last advanced; controller: its latest status (None: none seen). The
    lockstep protocol decides: the plant publishes /clock and the odometry, the generator
    answers /clock with the reference, the controller answers both with the command
    stamped like the odometry; the first message missing names its node.
    """
    k = clock_ns if clock_ns is not None else 0
    head = f'lockstep stalled at t = {k * 1e-9:.3f} s (no new step for {stalled:.1f} s): '
    if clock_ns is None:
        # No step was ever published (the plant stopped before its first /clock, e.g.
        # right after logging 'lockstep: starting'): nobody else had anything to answer.
        return head + 'kinematic_plant did not step on: it published no /clock step'
    if controller is None:
        return head + 'tracking_controller did not answer and published no /diagnostics'
    age, values, message = controller
    reasons = ', '.join(f'{key[len(DROPPED_PREFIX):]} {n}' for key, n in values.items()
                        if parse_drop_key(key) is not None and n != '0')
    if reasons:
        message += f'; dropped: {reasons}'
    odom_dropped = any(found is not None and found.topic == 'odom' and n != '0'
                       for found, n in ((parse_drop_key(key), n) for key, n in values.items()))
    if age > DIAGNOSTICS_FRESH:
        return head + (f'tracking_controller did not answer (not responding: no '
                       f'/diagnostics for {age:.1f} s)')
    if stamp_value(values.get(COMMAND_STAMP)) >= k:
        return head + 'kinematic_plant did not step on: the controller answered this step'
    if stamp_value(values.get(REFERENCE_STAMP)) < k:
        return head + ('reference_generator did not answer (the controller has no reference '
                       'sample for this step)')
    if values.get('active') == 'False':
        return head + 'tracking_controller did not answer: it is not active'
    if stamp_value(values.get(ODOM_STAMP)) < k:
        if not odom_dropped:
            return head + ('kinematic_plant did not step on: no odometry for this step '
                           'reached the controller')
        return head + (f'tracking_controller did not answer: it accepted no odometry for '
                       f'this step (its status: {message})')
    return head + f'tracking_controller did not answer (its status: {message})'
