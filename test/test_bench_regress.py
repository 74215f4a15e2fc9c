"""The benchmark's regression check (bench/regress.py): pure functions on results dicts."""

from __future__ import annotations

from pathlib import Path
import sys
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench import regress  # noqa: E402


def results(cpu: str, steps: float, cpu_us: float, calib: float = 60.0) -> dict[str, Any]:
    return {'started': 'then', 'suite': 'full',
            'machine': {'cpu_model': cpu, 'cores': 2},
            'section_calibration_us': {'lockstep': calib},
            'sections': {'lockstep': {'inproc': {'stack': {
                'steps_per_s': {'median': steps}, 'cpu_us_per_step': {'median': cpu_us}}}}}}


def verdict(old: dict[str, Any], new: dict[str, Any]) -> dict[str, Any]:
    out = regress.compare(new, old)
    assert out['checked'], out
    return out


def test_a_rate_is_flagged_below_seventy_percent_and_not_above() -> None:
    old = results('Xeon', 1000.0, 100.0)
    assert verdict(old, results('Xeon', 710.0, 100.0))['regressed'] == []
    flagged = verdict(old, results('Xeon', 690.0, 100.0))
    assert flagged['regressed'] == ['lockstep one process: stack steps/s']
    assert 'lockstep one process: stack steps/s: 1000 -> 690 (-31%' in regress.warning(flagged)


def test_a_time_is_flagged_above_one_point_three_and_a_faster_one_never() -> None:
    old = results('Xeon', 1000.0, 100.0)
    assert verdict(old, results('Xeon', 5000.0, 129.0))['regressed'] == []
    assert verdict(old, results('Xeon', 1000.0, 131.0))['regressed'] == [
        'lockstep one process: stack CPU µs per step']
    assert regress.warning(verdict(old, results('Xeon', 1000.0, 20.0))) == ''


def test_the_host_speed_is_reported_beside_the_regressions() -> None:
    flagged = verdict(results('Xeon', 1000.0, 100.0), results('Xeon', 500.0, 100.0, 120.0))
    assert flagged['host_speed_ratio'] == 2.0
    assert 'host is slower now' in regress.warning(flagged)


def test_another_machine_kind_is_not_compared() -> None:
    out = regress.compare(results('EPYC', 10.0, 1e4), results('Xeon', 1000.0, 100.0))
    assert not out['checked'] and 'different machine kind' in out['reason']
    assert regress.warning(out) == ''
    # The nominal frequency suffix alone does not make another kind.
    assert regress.compare(results('Xeon @ 2.00GHz', 1000.0, 100.0),
                           results('Xeon', 1000.0, 100.0))['checked']


def test_figures_missing_on_either_side_are_skipped() -> None:
    old = results('Xeon', 1000.0, 100.0)
    new = results('Xeon', 1.0, 1e6)
    del new['sections']['lockstep']
    out = regress.compare(new, old)
    assert out['checked'] and out['figures'] == [] and out['regressed'] == []
    assert not regress.compare(new, None)['checked']


def test_a_series_with_a_mode_far_from_its_median_is_flagged_bimodal() -> None:
    from bench.common import fmt_spread, spread

    # A measured series: two of five repetitions at a sixth of the rest.
    slow = spread([1795, 244, 265, 1902, 1643])
    assert slow['median'] == 1643 and slow['min'] == 244
    assert slow['outliers'] == [244.0, 265.0] and slow['bimodal']
    assert fmt_spread(slow).endswith('BIMODAL: 2 of 5 beyond 2x the median')
    # Noise of ±40 % is one mode.
    noisy = spread([1000, 700, 1400, 1100])
    assert noisy['outliers'] == [] and not noisy['bimodal']
    assert 'BIMODAL' not in fmt_spread(noisy)


def test_the_slowest_repetition_is_compared_too() -> None:
    def with_min(median: float, minimum: float) -> dict[str, Any]:
        out = results('Xeon', median, 100.0)
        out['sections']['lockstep']['inproc']['stack']['steps_per_s']['min'] = minimum
        return out

    # The median holds; the slowest repetition fell to a sixth: flagged.
    flagged = verdict(with_min(1500.0, 1300.0), with_min(1500.0, 250.0))
    assert flagged['regressed'] == ['lockstep one process: slowest repetition, steps/s']
