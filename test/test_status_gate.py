"""When the controller recomputes and publishes its status, without ROS.

core.controller.status_gate.
"""

from __future__ import annotations

from unicycle_tracking.core.controller.status_gate import StatusGate, level_key
from unicycle_tracking.core.controller.tracking import TrackingCore
from unicycle_tracking.core.law.cascade import Gains
from unicycle_tracking.core.reference.envelope import Envelope


def test_the_status_is_computed_when_the_key_or_the_published_level_changes() -> None:
    gate = StatusGate()
    key = (False, (False, True, True, True), False, False, 'track')
    assert gate.needs_status(key)
    assert gate.computed(key, 0)  # the first level: published
    gate.published = 0
    assert not gate.needs_status(key)
    other = (True, *key[1:])
    assert gate.needs_status(other)
    assert gate.computed(other, 2)
    gate.published = 2
    assert not gate.needs_status(other)
    # The same level at a new key is not published again.
    assert not gate.computed(key, 2)
    # A level published by someone else (the 1 Hz report) makes it look again.
    gate.published = 0
    assert gate.needs_status(key)


def test_the_key_follows_the_core() -> None:
    core = TrackingCore(Gains(0.5, 3.3), Envelope(1.5, 1.7, 0.5))
    key = level_key(core, '')
    assert key == (False, core.monitor.level_key, False, False, core.phase)
    assert level_key(core, 'odometry stale')[0] is True
    core.dropped['odom:stale'] += 1
    assert level_key(core, '')[3] is True
    assert core.status(stale='x').level == 2
