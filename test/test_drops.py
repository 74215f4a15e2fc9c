"""The drop reasons and their hints, and the status keys' parser, without ROS.

core.controller.drops and core.controller.status_keys.
"""

from __future__ import annotations

import math

from unicycle_tracking.core.controller.drops import DROP_HINTS, DropReason, drop_hint
from unicycle_tracking.core.controller.status_keys import (
    COMMAND_STAMP, NO_STAMP, ODOM_STAMP, REFERENCE_STAMP, DropKey, drop_counts, drop_key,
    parse_drop_key, stamp_value)
from unicycle_tracking.core.controller.tracking import TrackingCore
from unicycle_tracking.core.law.cascade import Gains
from unicycle_tracking.core.reference.envelope import Envelope


def test_the_reasons_are_the_recorded_strings() -> None:
    # Bags already recorded carry these keys: the values must never change.
    assert [r.value for r in DropReason] == [
        'malformed', 'non_finite', 'quaternion', 'future', 'stale', 'duplicate', 'out_of_order']
    assert f'odom:{DropReason.STALE}' == 'odom:stale'
    assert drop_key('odom', DropReason.OUT_OF_ORDER) == 'dropped_odom:out_of_order'


def test_every_reason_has_one_hint_and_an_unknown_one_is_shown_as_it_is() -> None:
    assert set(DROP_HINTS) == set(DropReason)
    assert drop_hint('quaternion') == 'an orientation that is not a unit quaternion'
    assert drop_hint('a_newer_reason') == 'a_newer_reason'


def test_the_parser_reads_drop_keys_only() -> None:
    assert parse_drop_key('dropped_reference_accel:non_finite') == DropKey(
        'reference_accel', 'non_finite')
    assert parse_drop_key('dropped') is None
    assert parse_drop_key('odom_stamp') is None
    values = {'dropped': '5', 'dropped_odom:stale': '3', 'dropped_odom:future': '0',
              'dropped_reference:stale': '2', 'dropped_odom:duplicate': 'x'}
    assert drop_counts(values) == {DropKey('odom', 'stale'): 3, DropKey('reference', 'stale'): 2}
    assert drop_counts(values, 'odom') == {DropKey('odom', 'stale'): 3}


def test_stamps_read_back_and_a_bad_value_is_none() -> None:
    assert stamp_value('123') == 123
    assert stamp_value(None) == stamp_value('') == stamp_value('1.5') == NO_STAMP == -1


def test_the_controller_writes_what_the_parser_reads() -> None:
    core = TrackingCore(Gains(0.5, 3.3), Envelope(1.5, 1.7, 0.5), stamp_tolerance=0.1)
    assert core.accept_odometry(10, 0.0, 0.0, (0.0, 0.0, 0.0, 2.0)) == DropReason.QUATERNION
    assert core.accept_odometry(20, math.nan, 0.0, (0.0, 0.0, 0.0, 1.0)) == 'non_finite'
    assert core.accept_odometry(5 * 10**9, 0.0, 0.0, (0.0, 0.0, 0.0, 1.0), now_ns=0) == 'future'
    values = core.status().values
    assert drop_counts(values) == {DropKey('odom', 'future'): 1,
                                   DropKey('odom', 'non_finite'): 1,
                                   DropKey('odom', 'quaternion'): 1}
    assert [stamp_value(values[k]) for k in (ODOM_STAMP, REFERENCE_STAMP, COMMAND_STAMP)] == \
        [NO_STAMP] * 3
