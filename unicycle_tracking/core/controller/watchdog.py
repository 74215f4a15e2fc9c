"""The controller's odometry watchdog: no fresh odometry for `timeout` seconds stops the robot.

Times are steady-clock seconds (time.monotonic in the node). Activation arms the watchdog
(odometry then has `timeout` from that moment to arrive); each accepted odometry message
feeds it; a periodic check past the timeout makes the inputs stale, which the controller
reports as an ERROR while it commands zero. The first check past the timeout is announced:
as a wait when no odometry was ever accepted (activated before the base's first message,
the robot never commanded), as a failure otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

__all__ = ['Expiry', 'OdometryWatchdog']


@dataclass(frozen=True)
class Expiry:
    """A check past the timeout: the stale reason, and what to announce the first time."""

    stale: str  # the stale inputs' message, for the status (ERROR)
    announcement: str = ''  # '' unless this is the first check past the timeout
    failure: bool = False  # the announcement is a failure (an error), not a wait


class OdometryWatchdog:
    """Tracks the age of the last accepted odometry against `timeout` (s)."""

    def __init__(self, timeout: float) -> None:
        self.timeout = timeout
        self.received = -math.inf  # steady time of the last accepted odometry
        self.stale = ''  # why the inputs are stale ('' while fresh)

    def arm(self, now: float) -> None:
        """Give odometry `timeout` from `now` to arrive (activation)."""
        self.received = max(self.received, now)

    def feed(self, now: float) -> bool:
        """Note odometry accepted at `now`; return whether it ends a stale spell."""
        self.received = now
        resumed = bool(self.stale)
        self.stale = ''
        return resumed

    def check(self, now: float, *, have_odometry: bool) -> Expiry | None:
        """Return the expiry when the last odometry is older than the timeout, else None.

        have_odometry: whether any odometry was ever accepted (it decides how the first
        expiry is announced).
        """
        age = now - self.received
        if age <= self.timeout:
            return None
        announcement, failure = '', False
        if not self.stale and not have_odometry:
            announcement = (f'no odometry yet {self.timeout:g} s after activation: '
                            'commanding zero until it comes')
        elif not self.stale:
            announcement = f'no fresh odometry for {self.timeout:g} s: stopping the robot'
            failure = True
        self.stale = (f'odometry stale: none fresh for {min(age, 1e9):.2f} s > '
                      f'odom_timeout = {self.timeout:g} s; commanding zero')
        return Expiry(self.stale, announcement, failure)
