"""Why the controller drops an input message: the reasons, and what each means for a robot.

core.controller.tracking decides the drops (TrackingCore.accept_*) and counts them by
'<topic>:<reason>' (core.controller.status_keys); the node logs them, `run` explains them while it
waits for odometry, and `inspect` warns about them in a recorded run, all in the words of
DROP_HINTS. The reasons are str-valued, so that the keys they make are the recorded strings.
"""

from __future__ import annotations

from enum import StrEnum

__all__ = ['DROP_HINTS', 'DropReason', 'drop_hint']


class DropReason(StrEnum):
    """A reason to drop an input message, in the order the controller checks them.

    MALFORMED is the node's (bytes that do not decode); the rest are core.controller.tracking's.
    """

    MALFORMED = 'malformed'
    NON_FINITE = 'non_finite'  # NaN or Inf anywhere
    QUATERNION = 'quaternion'  # norm off 1 by more than core.geometry.QUATERNION_TOLERANCE
    FUTURE = 'future'  # stamped more than stamp_tolerance ahead of the clock
    STALE = 'stale'  # odometry stamped more than stamp_tolerance behind it
    DUPLICATE = 'duplicate'  # the stamp of the last accepted message, other content
    OUT_OF_ORDER = 'out_of_order'  # an older stamp


# What a dropped odometry message means for a robot owner, and what to check. Each reads
# after a count ('120 stamped more than ...') and after a colon ('dropped: stamped ...').
DROP_HINTS: dict[str, str] = {
    DropReason.MALFORMED: 'bytes that do not decode as the message type',
    DropReason.NON_FINITE: 'NaN or Inf in the pose',
    DropReason.QUATERNION: 'an orientation that is not a unit quaternion',
    DropReason.FUTURE: "stamped more than odom_timeout ahead of the controller's clock: "
                       'check the clocks (chrony)',
    DropReason.STALE: "stamped more than odom_timeout behind the controller's clock: check "
                      'the clocks (chrony) or odom_timeout',
    DropReason.DUPLICATE: 'the stamp does not advance (unset or frozen stamps?)',
    DropReason.OUT_OF_ORDER: 'stamped before the last accepted one (stamps that go back)',
}


def drop_hint(reason: str) -> str:
    """Return the hint of a drop reason; an unknown one (a newer recorder's) as it is."""
    return DROP_HINTS.get(reason, reason)
