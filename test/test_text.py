"""analysis.text: the one convention of the text tables for missing and non-finite numbers."""

from __future__ import annotations

import math

from unicycle_tracking.analysis.text import MISSING, num, verdict, when


def test_a_missing_value_is_a_dash_everywhere() -> None:
    assert MISSING == '-'
    assert num(None) == num(None, '.1f', 'm') == verdict(None) == '-'


def test_numbers_with_their_format_and_unit() -> None:
    assert num(1.23456) == '1.235'
    assert num(1.23456, '.4f', 'm s') == '1.2346 m s'
    assert num(0.000123, '.4g') == '0.000123'
    assert num(math.inf, '.3f', 'm/s') == 'inf m/s'
    assert num(-math.inf) == '-inf'
    assert num(math.nan, '.2f') == 'nan'


def test_verdicts_and_times() -> None:
    assert (verdict(True), verdict(False)) == ('yes', 'NO')
    assert when(None) == 'never'
    assert when(1.234) == '1.23 s'
    assert when(1.5, 1, '') == '1.5'
