"""The lockstep watchdog: when sim time stops, name the node that did not answer.

Sim time stalled for STALL_RETRIES re-send periods of the plant (at least STALL_MIN
seconds) is a stall. The diagnosis itself is core.run_diagnosis.stall_reason, from the
last /clock stamp and the controller's /diagnostics (the stamps it has reached).
"""

from __future__ import annotations

import time

from ...core import run_diagnosis
from ...core.run_diagnosis import ControllerStatus
from .node import WatcherNode

__all__ = ['STALL_MIN', 'STALL_RETRIES', 'StallWatch']

# Lockstep watchdog: sim time stalled for this many lockstep_retry periods, and at least
# STALL_MIN seconds. A loaded machine can pause a healthy run for a second or two, and a
# process stopped for more than about 1 s has its Fast DDS shared-memory port declared dead
# by its peers: the messages queued in it are lost, and the reliable protocol repairs them
# at the writer's next periodic heartbeat, measured 2.2-2.3 s after the process resumed
# (docs/time_and_alignment.md). 5 s covers a 2 s stop and that repair.
STALL_RETRIES = 5
STALL_MIN = 5.0


class StallWatch(WatcherNode):
    """The watcher's lockstep stall timeout and diagnosis."""

    @property
    def stall_timeout(self) -> float:
        """Seconds without a new step after which a lockstep run is stalled."""
        return max(STALL_RETRIES * self.plan.lockstep_retry, STALL_MIN)

    def stall_reason(self) -> str:
        """Name the node that did not answer the current lockstep step, and why if known."""
        stalled = time.monotonic() - (self.advanced_at or time.monotonic())
        found = self._controller_status()
        return run_diagnosis.stall_reason(self.clock_ns, stalled,
                                          None if found is None else ControllerStatus(*found))
