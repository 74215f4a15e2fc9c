"""The keys of the controller's /diagnostics status that others read, and their parser.

core.controller.tracking (TrackingCore.status) writes them; `run`'s watcher reads the stamps to
tell which peer did not answer a lockstep step, and the drop counts to say why odometry does not
arrive; analysis.reader reads the drop counts from a recorded run. A drop count is keyed
'dropped_<topic>:<reason>' (core.controller.drops.DropReason), beside the total 'dropped'.
"""

from __future__ import annotations

from typing import Mapping, NamedTuple

__all__ = ['COMMAND_STAMP', 'DROPPED', 'DROPPED_PREFIX', 'NO_STAMP', 'ODOM_STAMP',
           'REFERENCE_STAMP', 'DropKey', 'drop_counts', 'drop_key', 'parse_drop_key',
           'stamp_value']

DROPPED = 'dropped'  # all input messages dropped, every reason together
DROPPED_PREFIX = 'dropped_'
# The stamps (ns) the controller has reached: the latest accepted odometry, the latest
# complete reference sample, the latest command; NO_STAMP before the first.
ODOM_STAMP = 'odom_stamp'
REFERENCE_STAMP = 'reference_stamp'
COMMAND_STAMP = 'command_stamp'
NO_STAMP = -1


class DropKey(NamedTuple):
    """A drop count's topic ('odom', 'reference', ...) and reason (a DropReason value)."""

    topic: str
    reason: str


def drop_key(topic: str, reason: str) -> str:
    """Return the status key of a drop count: 'dropped_<topic>:<reason>'."""
    return f'{DROPPED_PREFIX}{topic}:{reason}'


def parse_drop_key(key: str) -> DropKey | None:
    """Return the topic and reason of a 'dropped_<topic>:<reason>' key; None for another key.

    A key without ':<reason>' has reason ''. The total ('dropped') is not a drop key.
    """
    if not key.startswith(DROPPED_PREFIX):
        return None
    topic, _, reason = key[len(DROPPED_PREFIX):].partition(':')
    return DropKey(topic, reason)


def drop_counts(values: Mapping[str, str], topic: str | None = None) -> dict[DropKey, int]:
    """Return the positive drop counts in a status's values, in their order.

    Only `topic`'s if given. A count that is not an integer is left out.
    """
    counts: dict[DropKey, int] = {}
    for key, value in values.items():
        found = parse_drop_key(key)
        if found is None or (topic is not None and found.topic != topic):
            continue
        n = stamp_value(value)
        if n > 0:
            counts[found] = n
    return counts


def stamp_value(text: str | None) -> int:
    """Return the integer of a status value (a stamp, a count), or NO_STAMP (-1)."""
    try:
        return int(text) if text is not None else NO_STAMP
    except ValueError:
        return NO_STAMP
