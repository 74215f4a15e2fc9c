"""diff_drive_base's command path: which cmd_vel it takes, and how long a command holds.

As ros2_control's diff_drive_controller (Jazzy) does: a command holds until `timeout` after
its stamp (after its arrival, for a plain Twist), then the base stops; a TwistStamped whose
stamp is already older than the timeout is ignored (`stale`); a zero stamp is taken as
"now"; a future stamp counts as now. A non-finite command is ignored (`non_finite`).
Times are integer nanoseconds of the node clock.

The model is advanced lazily, from the time it has reached to each event: `catch_up_from`
bounds how far back it resumes after a stall, `hold_spans` splits the stretch at the
command's timeout.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

__all__ = ['MAX_CATCH_UP', 'CommandCheck', 'catch_up_from', 'check_command', 'hold_spans']

# Longest stretch of time the model catches up in one go (s): after a longer stall (a
# suspended process, a clock jump) the base resumes from where it was instead.
MAX_CATCH_UP = 1.0


@dataclass(frozen=True)
class CommandCheck:
    """The verdict on one cmd_vel: where its hold starts, or why it is ignored."""

    hold_from_ns: int | None  # when the command's hold starts; None: ignored
    rejected: str = ''  # why it is ignored: 'stale' or 'non_finite'
    zero_stamp: bool = False  # a TwistStamped stamped zero, taken as now
    age_ns: int = 0  # how far the stamp lies behind now (stale: more than the timeout)


def check_command(v: float, omega: float, stamp_ns: int | None, now_ns: int,
                  timeout_ns: int) -> CommandCheck:
    """Judge a command received at now_ns, stamped stamp_ns (None: a plain Twist)."""
    zero = stamp_ns == 0
    if stamp_ns is None or zero:
        hold_from = now_ns
    elif now_ns - stamp_ns > timeout_ns:
        return CommandCheck(None, 'stale', age_ns=now_ns - stamp_ns)
    else:
        hold_from = min(stamp_ns, now_ns)
    if not (math.isfinite(v) and math.isfinite(omega)):
        return CommandCheck(None, 'non_finite', zero)
    return CommandCheck(hold_from, zero_stamp=zero, age_ns=now_ns - hold_from)


def catch_up_from(last_ns: int | None, now_ns: int, max_ns: int) -> int:
    """Return where the model resumes to reach now_ns, having reached last_ns.

    From last_ns, but no more than max_ns back; from now_ns itself (nothing to run) on the
    first call (last_ns None) and when the clock went back.
    """
    if last_ns is None or now_ns < last_ns:
        return now_ns
    return max(last_ns, now_ns - max_ns)


def hold_spans(from_ns: int, to_ns: int, command: tuple[float, float],
               command_ns: int | None, timeout_ns: int
               ) -> list[tuple[int, float, float]]:
    """Return the spans (end_ns, v, omega) that cover (from_ns, to_ns], in order.

    The command, held since command_ns (None: none yet), up to command_ns + timeout_ns;
    zero after that.
    """
    spans: list[tuple[int, float, float]] = []
    start = from_ns
    while start < to_ns:
        end, (v, omega) = to_ns, (0.0, 0.0)
        if command_ns is not None:
            deadline = command_ns + timeout_ns
            if start < deadline:
                end, (v, omega) = min(to_ns, deadline), command
        spans.append((end, v, omega))
        start = end
    return spans
