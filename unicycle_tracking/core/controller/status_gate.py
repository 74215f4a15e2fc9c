"""When the controller recomputes and publishes its status, which it checks every step.

TrackingCore.status formats every monitor value (5-20 us a step), but its level depends
only on `level_key`: the stale inputs, the monitor's own key (BoundMonitor.level_key), the
last step's saturation, whether messages were dropped, and the phase. The gate recomputes
the status only when that key, or the level last published, changed since it last did, and
publishes it when its level differs from the one last published.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .tracking import TrackingCore

__all__ = ['StatusGate', 'level_key']


def level_key(core: TrackingCore, stale: str) -> tuple[object, ...]:
    """Return what the level of core.status(stale=stale) depends on."""
    step = core.last_step
    return (bool(stale), core.monitor.level_key,
            bool(step.saturated) if step is not None else False, core.dropped_total > 0,
            core.phase)


class StatusGate:
    """Remembers the key and level of the last status computed and the level published."""

    def __init__(self) -> None:
        self.published = -1  # the level last published (-1: none yet)
        self._key: tuple[object, ...] | None = None
        self._key_level = -1

    def needs_status(self, key: tuple[object, ...]) -> bool:
        """Whether the status must be computed again to know its level."""
        return key != self._key or self.published != self._key_level

    def computed(self, key: tuple[object, ...], level: int) -> bool:
        """Note a status computed at `key`; return whether its level is to be published."""
        self._key, self._key_level = key, level
        return level != self.published
