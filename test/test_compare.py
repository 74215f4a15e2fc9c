"""`unicycle-tracking compare`: the laws side by side, its JSON, figures, CSVs and errors."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
import shutil
import subprocess
import sys

import numpy as np
import pytest

from unicycle_tracking.analysis.compare import COMPARE_FIGURES, comparison_figures
from unicycle_tracking.cli import main
from unicycle_tracking.core.params.scenario import load_scenario
from unicycle_tracking.core.sim.pure import CSV_COLUMNS
from unicycle_tracking.core.study.comparison import METRIC_KEYS, comparison_gains, run_pure

LAWS = ('cascade', 'kanayama', 'linear_cascade')


def compare_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, object]:
    assert main(['compare', *args, '--json']) == 0
    data: dict[str, object] = json.loads(capsys.readouterr().out)
    return data


def test_json_has_exactly_the_documented_fields(capsys: pytest.CaptureFixture[str]) -> None:
    data = compare_json(capsys, 'straight_test1')
    assert set(data) == {'laws'}
    laws = data['laws']
    assert isinstance(laws, dict) and tuple(laws) == LAWS
    for law in LAWS:
        assert set(laws[law]) == {'gains', 'metrics'}
        assert tuple(laws[law]['metrics']) == METRIC_KEYS
    # Matched gains, by hand (docs/laws.md): k_e = 0.5, k_mu = 3.3, v_r,max = 1.6, omega_r = 0.
    assert laws['cascade']['gains'] == {'k_e': 0.5, 'k_mu': 3.3}
    assert laws['kanayama']['gains'] == pytest.approx(
        {'k_x': 0.5, 'k_y': 0.25 / 1.6 ** 2, 'k_theta': 1.0 / 1.6})
    assert laws['linear_cascade']['gains'] == {'c1': 3.3, 'c2': 1.0, 'c3': 0.0}
    m = {law: laws[law]['metrics'] for law in LAWS}
    # The paper's central claim on the straight line: linear_cascade does not converge.
    assert m['cascade']['converged'] and m['kanayama']['converged']
    assert not m['linear_cascade']['converged']
    assert m['linear_cascade']['ts_5cm'] is None and m['linear_cascade']['ts_1cm'] is None
    # Every law starts at e0 = (-1.7, -1.7) and the error only shrinks from there.
    for law in LAWS:
        assert m[law]['max_e'] == pytest.approx(math.hypot(1.7, 1.7))
        assert m[law]['saturated_s'] == 0.0
    # Peak v is the first command: the cascade's |D + iN| with D = 1.6 + 0.5 * 1.7 = 2.45,
    # N = 0.5 * 1.7; Kanayama's v_r cos(theta_e) + k_x x_e with x_e = 1.7 (cos 0.6 + sin 0.6).
    assert m['cascade']['peak_v'] == pytest.approx(math.hypot(2.45, 0.85))
    assert m['kanayama']['peak_v'] == pytest.approx(
        1.6 * math.cos(0.6) + 0.5 * 1.7 * (math.cos(0.6) + math.sin(0.6)))


def test_metrics_match_the_csv_by_definition(tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    data = compare_json(capsys, 'curvilinear', '--csv', str(tmp_path))
    for law in LAWS:
        path = tmp_path / f'curvilinear-{law}.csv'
        with path.open(newline='') as stream:
            rows = list(csv.reader(stream))
        assert tuple(rows[0]) == CSV_COLUMNS
        col = {name: np.array([float(r[i]) for r in rows[1:]]) for i, name in
               enumerate(rows[0])}
        assert len(col['t']) == 2001
        e = np.hypot(col['e_x'], col['e_y'])
        metrics = data['laws'][law]['metrics']  # type: ignore[index]
        for key, level in (('ts_5cm', 0.05), ('ts_1cm', 0.01)):
            above = np.flatnonzero(e >= level)
            want = None if above[-1] == len(e) - 1 else col['t'][above[-1] + 1]
            assert metrics[key] == pytest.approx(want)
        assert metrics['iae'] == pytest.approx(np.trapezoid(e, col['t']), rel=1e-12)
        assert metrics['effort'] == pytest.approx(
            np.trapezoid(col['v'] ** 2 + col['omega'] ** 2, col['t']), rel=1e-12)
        assert metrics['peak_omega'] == pytest.approx(np.abs(col['omega']).max())
        assert metrics['converged'] == bool(e[-1] < 0.01)


def test_never_is_null_and_the_table_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    data = compare_json(capsys, 'straight_test1', '--duration', '2.0')
    for law in LAWS:
        metrics = data['laws'][law]['metrics']  # type: ignore[index]
        assert metrics['ts_5cm'] is None and metrics['converged'] is False
    assert main(['compare', 'straight_test1', '--laws', 'linear_cascade,cascade']) == 0
    table = capsys.readouterr().out
    lines = table.splitlines()
    header = lines[next(i for i, line in enumerate(lines) if line.startswith('settling')) - 1]
    assert header.split() == ['linear_cascade', 'cascade']
    assert 'never' in table and 'NO' in table
    assert 'linear_cascade: c1 = 3.3, c2 = 1, c3 = 0' in table


def test_gain_overrides(capsys: pytest.CaptureFixture[str]) -> None:
    data = compare_json(capsys, 'straight_test1', '--gains',
                        'kanayama:k_x=1.0,linear_cascade:c3=0.5,c2=2.0')
    laws = data['laws']
    assert laws['kanayama']['gains']['k_x'] == 1.0  # type: ignore[index]
    assert laws['kanayama']['gains']['k_theta'] == pytest.approx(0.625)  # type: ignore[index]
    assert laws['linear_cascade']['gains'] == {'c1': 3.3, 'c2': 2.0, 'c3': 0.5}  # type: ignore


@pytest.mark.parametrize('args, message', [
    (['--gains', 'kanayama:k_x=-1'], 'error: kanayama: gain k_x must be > 0, got -1.0'),
    (['--gains', 'k_x=1'], "error: gain 'k_x=1' has no law"),
    (['--laws', 'cascade,pid'], "error: unknown law 'pid'"),
    (['--laws', 'cascade', '--gains', 'kanayama:k_x=1'],
     'error: gains given for kanayama, which is not among the laws compared'),
    (['--laws', 'cascade,cascade'], 'error: a law is listed twice'),
])
def test_bad_input_is_one_line_and_exit_2(args: list[str], message: str,
                                          capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['compare', 'straight_test1', *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count('\n') == 1


LIMITED = '''\
/**:
  ros__parameters:
    scenario: limited
    dt: 0.01
    duration: 10.0
    profile: {type: constant_twist, v: 1.6, omega: 0.0}
    start: {x: -1.7, y: -1.7, theta: 0.6}
    gains: {k_e: 0.5, k_mu: 3.3}
tracking_controller:
  ros__parameters:
    limits: {v_max: 2.0, omega_max: 1.0}
'''


def test_limits_are_applied_and_timed(tmp_path: Path,
                                      capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / 'limited.yaml'
    path.write_text(LIMITED)
    data = compare_json(capsys, str(path))
    for law in LAWS:
        metrics = data['laws'][law]['metrics']  # type: ignore[index]
        assert metrics['peak_v'] <= 2.0 + 1e-12 and metrics['peak_omega'] <= 1.0 + 1e-12
    # The cascade's first command is v = 2.593 m/s > 2: saturated from t = 0.
    assert data['laws']['cascade']['metrics']['saturated_s'] >= 0.01  # type: ignore[index]
    sc = load_scenario(path)
    runs = run_pure(sc, comparison_gains(sc, ['cascade']))
    r = runs['cascade'].result
    limited = (np.abs(r.v) >= 2.0 - 1e-12) | (np.abs(r.omega) >= 1.0 - 1e-12)
    assert runs['cascade'].metrics.saturated_s == pytest.approx(0.01 * limited[:-1].sum())


def test_plots(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['compare', 'spiral_comparative', '--plots', str(tmp_path)]) == 0
    for name in COMPARE_FIGURES:
        assert (tmp_path / f'compare_{name}.png').stat().st_size > 10_000
    sc = load_scenario('spiral_comparative')
    runs = run_pure(sc, comparison_gains(sc, list(LAWS)))
    figures = comparison_figures(runs, title='t')
    e_axes = figures['e_norm'].axes[0]
    assert e_axes.get_yscale() == 'log'
    lines = e_axes.get_lines()
    for i, law in enumerate(LAWS):
        assert lines[i].get_label() == law
        np.testing.assert_allclose(lines[i].get_ydata(), runs[law].result.e_norm)
    xy = figures['xy'].axes[0].get_lines()
    assert [line.get_label() for line in xy] == ['reference', *LAWS]
    top, bottom = figures['commands'].axes
    np.testing.assert_allclose(top.get_lines()[3].get_ydata(), runs['linear_cascade'].result.v)
    np.testing.assert_allclose(bottom.get_lines()[1].get_ydata(), runs['cascade'].result.omega)


def test_spiral_cascade_is_faster_than_linear_cascade(capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    # Sec. 4.3's kind of comparison: the cascade law settles before the linear cascaded law
    # on the spiral at matched gains (the paper: about 4 s against about 6 s for its [26]).
    data = compare_json(capsys, 'spiral_comparative', '--laws', 'cascade,linear_cascade')
    m = {law: data['laws'][law]['metrics'] for law in ('cascade', 'linear_cascade')}  # type: ignore
    assert m['cascade']['converged'] and m['linear_cascade']['converged']
    assert m['cascade']['ts_1cm'] < m['linear_cascade']['ts_1cm']


@pytest.mark.ros
def test_stack_records_one_bag_per_law_and_equals_the_simulator(tmp_path: Path) -> None:
    pytest.importorskip('rclpy')
    exe = shutil.which('unicycle-tracking')
    cmd = [exe] if exe else [sys.executable, '-m', 'unicycle_tracking.cli']
    common = ['compare', 'curvilinear', '--duration', '1.5', '--laws',
              'kanayama,linear_cascade', '--json']
    done = subprocess.run([*cmd, *common, '--stack', '--bag-dir', str(tmp_path)],
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    stack = json.loads(done.stdout)
    pure = json.loads(subprocess.run([*cmd, *common], capture_output=True, text=True,
                                     check=True, timeout=120).stdout)
    bags = sorted(p for p in tmp_path.iterdir() if p.is_dir() and not p.name.endswith('.logs'))
    assert sorted(b.name.split('curvilinear-')[-1] for b in bags) == ['kanayama',
                                                                      'linear_cascade']
    for bag in bags:
        info = json.loads((bag.parent / f'{bag.name}.logs' / 'run.json').read_text())
        law = bag.name.split('curvilinear-')[-1]
        assert info['law'] == law
        assert info['law_gains'] == stack['laws'][law]['gains']
        # inspect says that the paper's bounds do not apply to the law the bag ran.
        from unicycle_tracking.analysis.inspection import inspect_bag

        warnings = inspect_bag(bag).warnings
        assert any(f'the run used the {law} law' in w for w in warnings), warnings
    for law in ('kanayama', 'linear_cascade'):
        assert stack['laws'][law]['gains'] == pure['laws'][law]['gains']
        for key in METRIC_KEYS:
            got, want = stack['laws'][law]['metrics'][key], pure['laws'][law]['metrics'][key]
            if isinstance(want, float):
                assert got == pytest.approx(want, abs=1e-9), (law, key)
            else:
                assert got == want, (law, key)


def test_a_diverged_run_is_an_error_and_json_stays_strict(
        capsys: pytest.CaptureFixture[str]) -> None:
    """A law driven out of the floating-point range is refused, not NaN metrics with exit 0.

    NaN, where a metric has none, is null in the JSON, which strict parsers take.
    """
    import json

    from unicycle_tracking.analysis.jsonout import dumps
    from unicycle_tracking.cli import main

    # c2 = 1000 1/s is inside the schema, but at dt = 0.01 s (c2·dt = 10) the sampled linear
    # cascade overflows to inf within a few seconds.
    assert main(['compare', 'curvilinear', '--laws', 'linear_cascade', '--gains',
                 'linear_cascade:c2=1000', '--json']) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    (line,) = captured.err.strip().splitlines()
    assert line.startswith('error: ') and 'left the floating-point range' in line
    text = dumps({'metric': math.nan, 'rows': [math.inf, 1.0]})
    assert 'NaN' not in text and 'Infinity' not in text and 'null' in text

    def refuse(constant: str) -> None:
        raise ValueError(constant)

    data = json.loads(text, parse_constant=refuse)
    assert data  # parsed without NaN or Infinity
