"""diff_drive_base's command checks and hold (core.sim.base_commands), without ROS."""

from __future__ import annotations

import math

from unicycle_tracking.core.sim.base_commands import (
    CommandCheck, catch_up_from, check_command, hold_spans)

NOW = 10**18
TIMEOUT = 500_000_000  # 0.5 s


def test_a_fresh_stamp_holds_from_the_stamp_and_a_future_one_from_now() -> None:
    assert check_command(1.0, 0.0, NOW - 100, NOW, TIMEOUT) == CommandCheck(NOW - 100,
                                                                            age_ns=100)
    assert check_command(1.0, 0.0, NOW - TIMEOUT, NOW, TIMEOUT).hold_from_ns == NOW - TIMEOUT
    assert check_command(1.0, 0.0, NOW + 10**9, NOW, TIMEOUT) == CommandCheck(NOW)


def test_a_stamp_older_than_the_timeout_is_stale() -> None:
    check = check_command(1.0, 0.0, NOW - TIMEOUT - 1, NOW, TIMEOUT)
    assert check == CommandCheck(None, 'stale', age_ns=TIMEOUT + 1)
    # Stale first: a stale non-finite command counts as stale.
    assert check_command(math.nan, 0.0, NOW - 10**9, NOW, TIMEOUT).rejected == 'stale'


def test_a_zero_stamp_or_a_plain_twist_holds_from_now() -> None:
    assert check_command(1.0, 0.0, 0, NOW, TIMEOUT) == CommandCheck(NOW, zero_stamp=True)
    assert check_command(1.0, 0.0, None, NOW, TIMEOUT) == CommandCheck(NOW)


def test_non_finite_commands_are_ignored() -> None:
    for v, omega in ((math.nan, 0.0), (0.0, math.inf), (-math.inf, 1.0)):
        assert check_command(v, omega, NOW, NOW, TIMEOUT) == CommandCheck(None, 'non_finite')
    assert check_command(math.nan, 0.0, 0, NOW, TIMEOUT) == \
        CommandCheck(None, 'non_finite', zero_stamp=True)


def test_the_command_holds_until_its_timeout_then_zero() -> None:
    t0 = NOW
    assert hold_spans(t0, t0 + 900_000_000, (1.0, 0.5), t0, TIMEOUT) == \
        [(t0 + TIMEOUT, 1.0, 0.5), (t0 + 900_000_000, 0.0, 0.0)]
    assert hold_spans(t0, t0 + 100, (1.0, 0.5), t0, TIMEOUT) == [(t0 + 100, 1.0, 0.5)]
    assert hold_spans(t0 + TIMEOUT, t0 + 10**9, (1.0, 0.5), t0, TIMEOUT) == \
        [(t0 + 10**9, 0.0, 0.0)]
    assert hold_spans(t0, t0 + 100, (1.0, 0.5), None, TIMEOUT) == [(t0 + 100, 0.0, 0.0)]
    assert hold_spans(t0, t0, (1.0, 0.5), t0, TIMEOUT) == []


def test_catch_up_is_bounded_and_restarts_after_the_clock_went_back() -> None:
    second = 10**9
    assert catch_up_from(None, NOW, second) == NOW
    assert catch_up_from(NOW, NOW - 5, second) == NOW - 5
    assert catch_up_from(NOW, NOW + second, second) == NOW
    assert catch_up_from(NOW, NOW + 10 * second, second) == NOW + 9 * second
