"""What the recorded streams of a run must be (shared by the run and fault tests).

Lockstep: every step once, re-sent steps identical, nothing else. A lockstep step can be
re-sent (the plant repeats a step whose answer is late), so a recorded topic may hold a
stamp more than once. What matters is that the distinct stamps are exactly the run's steps,
that each repeat is identical to the first copy, and that the count is the steps plus the
re-sends the node itself reported. Realtime: odometry flows when the reference starts.
"""

from __future__ import annotations

import re
from collections.abc import Hashable, Sequence
from pathlib import Path

__all__ = ['JITTER_PERIODS', 'check_stream', 'first_reference_has_odometry', 'logged_count',
           'step_stamps']

# Realtime: one odometry period is 10-20 ms; on this shared 2-core machine the odometry
# ticks are late by up to tens of ms under load, so the bound is 10 periods. The fault it
# guards against is seconds without odometry after the reference started.
JITTER_PERIODS = 10


def step_stamps(steps: int, dt_ns: int, first: int = 0) -> list[int]:
    """Return the stamps of steps first .. first + steps - 1 (integer nanoseconds)."""
    return [k * dt_ns for k in range(first, first + steps)]


def check_stream(name: str, items: Sequence[tuple[int, Hashable]], stamps: Sequence[int],
                 repeats: int) -> None:
    """Assert that `items` ((stamp, content) in receipt order) covers `stamps` exactly.

    Each stamp appears at least once with one content; the number of extra copies is
    `repeats` (0 for a topic that must never repeat).
    """
    first: dict[int, Hashable] = {}
    for stamp, content in items:
        if stamp in first:
            assert content == first[stamp], f'{name}: a repeat of {stamp} differs'
        else:
            first[stamp] = content
    missing = sorted(set(stamps) - set(first))
    extra = sorted(set(first) - set(stamps))
    assert not missing and not extra, \
        f'{name}: {len(missing)} steps missing (first {missing[:3]}), {len(extra)} unexpected ' \
        f'(first {extra[:3]})'
    assert len(items) == len(stamps) + repeats, \
        f'{name}: {len(items)} messages for {len(stamps)} steps and {repeats} re-sent'


def logged_count(log: str | Path, pattern: str) -> int:
    """Return the integer of the last match of `pattern` (one group) in a node's log."""
    text = Path(log).read_text(errors='replace') if isinstance(log, Path) else log
    found = re.findall(pattern, text)
    assert found, f'{pattern!r} not in the log:\n{text[-2000:]}'
    return int(found[-1])


def first_reference_has_odometry(odom: Sequence[int], refs: Sequence[int],
                                 period_ns: int) -> int:
    """Assert that odometry flowed before the reference started and at its first sample.

    `odom` and `refs` are header stamps (ns). Return the age of the last odometry stamped
    at or before the first reference sample.
    """
    r0 = min(refs)
    before = [s for s in odom if s <= r0]
    assert len(before) >= 10, f'{len(before)} odometry samples before the reference started'
    assert any(s > r0 for s in odom), 'no odometry after the reference started'
    age = r0 - max(before)
    # At least 0.3 s: a stall (20-150 ms here) over r0 leaves the last odometry before it
    # that old; the fault this guards against is a reference started without odometry.
    assert age <= max(JITTER_PERIODS * period_ns, 300_000_000), \
        f'odometry {age * 1e-6:.1f} ms old at the first reference sample'
    return age
