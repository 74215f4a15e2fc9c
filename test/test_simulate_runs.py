"""`simulate` runs what the stack runs: whole steps within the duration, and the limits."""

from __future__ import annotations

import csv
from pathlib import Path

import pytest

from unicycle_tracking.cli import main
from unicycle_tracking.core.sim.pure import step_count


@pytest.mark.parametrize('duration, dt, steps', [
    (20.0, 0.01, 2000), (12.347, 0.01, 1234), (20.0, 0.3, 66), (1.0, 0.7, 1),
    (0.3 * 3, 0.3, 3),  # 0.8999999999999999 / 0.3: a whole number of steps, rounded down
    (5.0, 0.05, 100),
])
def test_step_count_is_the_whole_steps_in_the_duration(duration: float, dt: float,
                                                       steps: int) -> None:
    assert step_count(duration, dt) == steps
    assert steps * dt <= duration + 1e-9  # never past the duration


def rows(path: Path) -> list[dict[str, str]]:
    with path.open(newline='') as stream:
        return list(csv.DictReader(stream))


def test_a_recorded_trajectory_of_any_length_simulates_to_its_end(tmp_path: Path) -> None:
    """12.347 s of a straight line at 1 m/s, as a recording ends: the last step at 12.34 s."""
    times = [k * 12.347 / 200 for k in range(201)]
    (tmp_path / 'rec.csv').write_text('t,x,y,theta\n' + ''.join(f'{t!r},{t!r},0,0\n'
                                                                 for t in times))
    scenario = tmp_path / 'rec.yaml'
    scenario.write_text('/**:\n  ros__parameters:\n    dt: 0.01\n    duration: 12.347\n'
                        '    profile: {type: file, path: rec.csv}\n')
    out = tmp_path / 'out.csv'
    assert main(['simulate', str(scenario), '--out', str(out)]) == 0
    table = rows(out)
    assert len(table) == 1235 and float(table[-1]['t']) == pytest.approx(12.34)
    assert float(table[-1]['x_r']) == pytest.approx(12.34, abs=1e-9)


def test_simulate_applies_the_scenarios_limits(tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    scenario = tmp_path / 'limits.yaml'
    scenario.write_text(
        '/**:\n  ros__parameters:\n    dt: 0.01\n    duration: 10.0\n'
        '    profile: {type: constant_twist, v: 1.0, omega: 0.0}\n'
        '    start: {x: -1.0, y: -1.0, theta: 0.5}\n'
        'tracking_controller:\n  ros__parameters:\n'
        '    limits: {v_max: 1.2, omega_max: 0.5, accel_max: 0.5}\n')
    out = tmp_path / 'out.csv'
    assert main(['simulate', str(scenario), '--out', str(out)]) == 0
    table = rows(out)
    v = [float(r['v']) for r in table]
    omega = [float(r['omega']) for r in table]
    assert max(abs(x) for x in v) == pytest.approx(1.2)
    assert max(abs(w) for w in omega) <= 0.5
    assert all(abs(b - a) <= 0.5 * 0.01 + 1e-12 for a, b in zip(v, v[1:]))
    capsys.readouterr()
    assert main(['simulate', str(scenario), '--out', str(out), '--continuous']) == 0
    assert 'limits.* of the scenario are not applied in --continuous' in capsys.readouterr().out
