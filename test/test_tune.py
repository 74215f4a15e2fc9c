"""`tune`: the gain grid, the per-pair figures against the pure simulator, the paper's claim.

The per-pair reductions are checked against an independent oracle (simulate_sampled and
comparison.law_metrics, one start at a time, over the whole time series); the Pareto front
against a brute-force dominance check; and Sec. 4.2's claim (Test 2's smaller gains certify
a larger region and settle more slowly) against the tuning table of both tests.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from unicycle_tracking.cli import main
from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.law.bounds import compute_bounds
from unicycle_tracking.core.law.cascade import Gains
from unicycle_tracking.core.limits import CommandLimits
from unicycle_tracking.core.params.scenario import load_scenario
from unicycle_tracking.core.sim.batch import BatchReference
from unicycle_tracking.core.sim.pure import StartPose, simulate_sampled
from unicycle_tracking.core.study.comparison import law_metrics, scenario_limits
from unicycle_tracking.core.study.tune import (
    DIVERGED_E, TuneSpec, _reduce, pareto_front, parse_axis, random_starts, run_chunk)

GRID = ['--k-e', '0.2:0.5:2', '--k-mu', '0.7:3.3:2']  # holds Test 1's and Test 2's gains


def _strict(text: str) -> Any:
    def refuse(name: str) -> None:
        raise AssertionError(f'{name} in the JSON')

    return json.loads(text, parse_constant=refuse)


def test_axes_are_geometric_with_exact_ends() -> None:
    values = parse_axis('0.1:10:5', 'k-e').values()
    assert values[0] == 0.1 and values[-1] == 10.0
    ratios = np.diff(np.log(values))
    np.testing.assert_allclose(ratios, math.log(10.0) / 2, rtol=1e-12)  # x sqrt(10) a step
    assert parse_axis('1:3:3', 'k-e', log=False).values() == [1.0, 2.0, 3.0]
    assert parse_axis('0.4', 'k-mu').values() == [0.4]
    for text, message in (('1:0.5:3', 'reversed or empty'), ('0:1:3', 'gains must be > 0'),
                          ('1:2:0', 'the grid is empty'), ('-1', 'gains must be > 0'),
                          ('1:2', 'give LO:HI:N'), ('1:2:x', 'give LO:HI:N'),
                          ('1:1:3', 'reversed or empty'), ('nan:1:2', 'must be finite')):
        with pytest.raises(ConfigError, match=message):
            parse_axis(text, 'k-e')


@settings(max_examples=60, deadline=None)
@given(st.lists(st.tuples(st.floats(0, 100), st.floats(0, 100)), min_size=1, max_size=40,
                unique=True))
def test_pareto_front_is_the_set_no_point_dominates(points: list[tuple[float, float]]) -> None:
    def dominated(p: tuple[float, float]) -> bool:
        return any(q[0] <= p[0] and q[1] <= p[1] and q != p for q in points)

    expected = {i for i, p in enumerate(points) if not dominated(p)}
    # Equal points dominate nothing and are not dominated: the front keeps one of them.
    front = pareto_front(points)
    assert {points[i] for i in front} == {points[i] for i in expected}
    assert [points[i][0] for i in front] == sorted(points[i][0] for i in front)


def test_pair_figures_equal_the_pure_simulator_under_limits() -> None:
    """Each pair's reductions equal law_metrics of simulate_sampled, start by start."""
    sc = load_scenario('curvilinear', duration=12.0)
    limits = CommandLimits(v_max=2.0, omega_max=1.5, accel_max=3.0, alpha_max=6.0)
    poses = random_starts((sc.start.x, sc.start.y, sc.start.theta), (0.3, 0.3, 0.2), 4, 7)
    pairs = [(0.5, 3.3), (1.2, 2.0), (0.3, 0.8)]
    reference = BatchReference.sample(sc.profile, dt=sc.dt, duration=sc.duration)
    spec = TuneSpec(reference, sc.gains, tuple(pairs), poses, limits, pairs_per_chunk=2)
    chunks = [run_chunk(spec, i) for i in range(spec.chunks)]
    assert [c.first for c in chunks] == [0, 2] and spec.chunks == 2
    got = [m for c in chunks for m in c.metrics]
    for (k_e, k_mu), metrics in zip(pairs, got):
        runs = []
        for pose in poses:
            r = simulate_sampled(sc.profile, Gains(k_e, k_mu), StartPose(*map(float, pose)),
                                 dt=sc.dt, duration=sc.duration, limits=limits)
            runs.append(law_metrics(r.t, r.e_x, r.e_y, r.v, r.omega,
                                    saturated_s=r.saturated_time))
        ts5 = [math.inf if m.ts_5cm is None else m.ts_5cm for m in runs]
        ts1 = [math.inf if m.ts_1cm is None else m.ts_1cm for m in runs]
        assert metrics.ts_5cm_median == pytest.approx(float(np.median(ts5)), abs=1e-9)
        assert metrics.ts_5cm_worst == pytest.approx(max(ts5), abs=1e-9)
        assert metrics.ts_1cm_worst == pytest.approx(max(ts1), abs=1e-9)
        assert metrics.start_ts_5cm == pytest.approx(ts5[0], abs=1e-9)
        assert metrics.max_e == pytest.approx(max(m.max_e for m in runs), rel=1e-9)
        assert metrics.effort == pytest.approx(float(np.median([m.effort for m in runs])),
                                               rel=1e-9)
        assert metrics.peak_omega == pytest.approx(max(m.peak_omega for m in runs), rel=1e-9)
        assert metrics.saturated == pytest.approx(
            float(np.mean([m.saturated_s for m in runs])) / sc.duration, abs=1e-9)
        assert metrics.converged == float(np.mean([m.converged for m in runs]))
        assert metrics.diverged_starts == 0
    assert max(m.saturated for m in got) > 0.0  # the limits act


def test_a_diverged_start_is_counted_and_left_out_of_the_figures() -> None:
    finite = {'e_x': np.array([0.001, 0.002, np.nan]), 'e_y': np.zeros(3),
              'max_e': np.array([1.0, 2.0, np.inf]),
              'settle_time': np.array([3.0, np.nan, np.nan]),
              'settle_time_fine': np.array([4.0, 5.0, np.nan]),
              'effort': np.array([10.0, 30.0, np.nan]), 'peak_v': np.array([1.0, 2.0, 9.0]),
              'peak_omega': np.array([0.5, 0.7, np.nan]),
              'saturated': np.array([0.0, 0.5, 1.0])}
    m = _reduce(finite)
    assert m.diverged_starts == 1
    assert (m.max_e, m.effort, m.peak_v, m.peak_omega, m.saturated) == (2.0, 20.0, 2.0, 0.7,
                                                                         0.25)
    assert m.ts_5cm_median == math.inf and m.ts_1cm_median == 5.0 and m.ts_1cm_worst == math.inf
    assert m.converged == pytest.approx(2 / 3)
    far = dict(finite, max_e=np.array([1.0, DIVERGED_E * 2, 1.0]),
               e_x=np.array([0.001, 0.002, 0.003]), effort=np.array([10.0, 30.0, 50.0]),
               peak_omega=np.ones(3))
    assert _reduce(far).diverged_starts == 1 and _reduce(far).effort == 30.0


def _tune(args: list[str], capsys: pytest.CaptureFixture[str]) -> dict[str, Any]:
    assert main(['tune', *args, '--json', '--quiet', '--workers', '1']) == 0
    data: dict[str, Any] = _strict(capsys.readouterr().out)
    return data


def _row(data: dict[str, Any], k_e: float, k_mu: float) -> dict[str, Any]:
    row: dict[str, Any] = next(r for r in data['pairs'] if (r['k_e'], r['k_mu']) == (k_e, k_mu))
    return row


def _settle(value: float | None) -> float:
    return math.inf if value is None else value


@pytest.mark.parametrize('name', ['straight_test1', 'straight_test2'])
def test_sec_4_2_smaller_gains_certify_more_and_settle_slower(
        name: str, capsys: pytest.CaptureFixture[str]) -> None:
    """From the tuning table of each test: Test 2's gains vs Test 1's, same starts."""
    data = _tune([name, *GRID, '--starts', '20', '--duration', '40'], capsys)
    test1, test2 = _row(data, 0.5, 3.3), _row(data, 0.2, 0.7)
    sc = load_scenario(name)
    for reading, factor in (('printed', 1.0), ('proof', 2.0)):
        # The table's radius is the bound of core/law/bounds.py, and larger for Test 2's gains.
        own = compute_bounds(Gains(0.2, 0.7), sc.envelope, q1_factor=factor).e0_bound
        assert test2['readings'][reading]['e0'] == own
        assert test2['readings'][reading]['e0'] > 2.0 * test1['readings'][reading]['e0']
    for key in ('ts_5cm_median', 'ts_5cm_worst', 'ts_1cm_median', 'start_ts_5cm'):
        slow, fast = _settle(test2['metrics'][key]), _settle(test1['metrics'][key])
        assert math.isfinite(fast) and slow > 1.5 * fast, key
    # Each test's own start against its own gains: Test 1's, ||e0|| = 1.7 sqrt(2) = 2.40 m,
    # is inside both readings' (54); Test 2's, 4.5 sqrt(2) = 6.364 m, only inside the proof
    # reading's (6.37 m), not the printed one's (5.43 m).
    own_row = test1 if name == 'straight_test1' else test2
    norm = math.hypot(sc.start.x, sc.start.y)
    for reading in ('printed', 'proof'):
        inside = norm < own_row['readings'][reading]['e0']
        assert own_row['readings'][reading]['start_certified'] == inside
    assert own_row['readings']['proof']['start_certified']
    assert own_row['readings']['printed']['start_certified'] == (name == 'straight_test1')


def test_pairs_past_the_sampled_limit_are_marked_not_simulated(
        capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    data = _tune(['straight_test1', '--k-e', '0.5', '--k-mu', '2:250:3', '--starts', '3',
                  '--duration', '5', '--csv', str(tmp_path / 't.csv')], capsys)
    statuses = [r['status'] for r in data['pairs']]
    assert statuses == ['ok', 'ok', 'past_stability_limit']  # k_mu dt = 0.02, 0.224, 2.5
    past = data['pairs'][2]
    assert past['metrics'] is None and past['sampled']['k_mu_dt'] == pytest.approx(2.5)
    assert data['grid'] == {'pairs': 3, 'simulated': 2, 'chunks': 1}
    assert data['pairs'][1]['sampled']['rings'] is False
    lines = (tmp_path / 't.csv').read_text().splitlines()
    assert len(lines) == 4 and lines[3].split(',')[2] == 'past_stability_limit'


def test_outputs_and_the_written_scenario(capsys: pytest.CaptureFixture[str],
                                          tmp_path: Path) -> None:
    out = tmp_path / 'chosen.yaml'
    assert main(['tune', 'straight_test1', *GRID, '--starts', '5', '--duration', '15',
                 '--quiet', '--plots', str(tmp_path / 'fig'), '--write-scenario', str(out),
                 '--workers', '1']) == 0
    text = capsys.readouterr().out
    assert 'recommended: k_e = 0.5, k_mu = 3.3' in text and 'rule: among the pairs' in text
    chosen = load_scenario(out)
    assert (chosen.gains.k_e, chosen.gains.k_mu) == (0.5, 3.3)
    assert chosen.profile == load_scenario('straight_test1').profile
    pngs = sorted(p.name for p in (tmp_path / 'fig').iterdir())
    assert pngs == ['tune_straight_test1_heatmaps.png', 'tune_straight_test1_pareto.png']
    assert all((tmp_path / 'fig' / p).read_bytes()[:4] == b'\x89PNG' for p in pngs)


def test_limits_of_the_scenario_are_applied(capsys: pytest.CaptureFixture[str],
                                            tmp_path: Path) -> None:
    source = Path(__file__).resolve().parents[1] / 'config' / 'straight_test1.yaml'
    limited = tmp_path / 'limited.yaml'
    limited.write_text(source.read_text().replace(
        '    gains:\n', '    limits:\n      omega_max: 0.3\n      v_max: 2.0\n    gains:\n'))
    assert scenario_limits(load_scenario(limited)).omega_max == 0.3
    data = _tune([str(limited), '--k-e', '0.5', '--k-mu', '3.3', '--starts', '4',
                  '--duration', '5'], capsys)
    m = data['pairs'][0]['metrics']
    assert data['limits']['omega_max'] == 0.3 and m['peak_omega'] == pytest.approx(0.3)
    assert m['peak_v'] <= 2.0 and m['saturated'] > 0.0


@pytest.mark.parametrize('args, message', [
    (['--k-e', '1:0.5:3'], 'error: --k-e 1:0.5:3: the range is reversed or empty'),
    (['--k-mu', '0:1:3'], 'error: --k-mu: gains must be > 0, got 0'),
    (['--k-e', '0.1:1:0'], 'error: --k-e: the grid is empty (N = 0)'),
    (['--starts', '0'], 'error: --starts must be >= 1, got 0'),
    (['--start-box', '1,2'], "error: --start-box '1,2': give three finite half-widths"),
    (['--seed', '-3'], 'error: --seed must be >= 0, got -3'),
    (['--write-scenario', '/nonexistent/dir/x.yaml', '--k-e', '0.5', '--k-mu', '3.3',
      '--starts', '1', '--duration', '1'],
     'error: /nonexistent/dir/x.yaml: the folder /nonexistent/dir does not exist'),
])
def test_tune_bad_input(args: list[str], message: str,
                        capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['tune', 'straight_test1', *args, '--quiet']) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count('\n') == 1, err


def test_memory_does_not_grow_with_the_grid() -> None:
    """A chunk returns a few numbers per pair: its pickled size is independent of the steps."""
    import pickle

    sc = load_scenario('straight_test1', duration=2.0)
    poses = random_starts((sc.start.x, sc.start.y, sc.start.theta), (0.5, 0.5, 0.3), 99, 0)
    sizes = []
    for duration in (1.0, 4.0):
        reference = BatchReference.sample(sc.profile, dt=sc.dt, duration=duration)
        spec = TuneSpec.build(reference, sc.gains, [(0.5, 3.3)] * 4, poses,
                              scenario_limits(sc))
        sizes.append(len(pickle.dumps(run_chunk(spec, 0))))
    assert sizes[0] == sizes[1] < 3000


def test_a_diverging_pair_is_a_marked_row_without_nan(capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    """The linear cascaded law at c2 dt = 2 k_e dt = 3.98 diverges; the row says so."""
    data = _tune(['curvilinear', '--dt', '0.1', '--duration', '30', '--law', 'linear_cascade',
                  '--k-e', '1:19.9:2', '--k-mu', '1', '--starts', '10', '--start-box', '2,2,3'],
                 capsys)  # _tune parses the JSON strictly: a NaN or Infinity fails it
    calm, wild = data['pairs']
    assert calm['status'] == 'ok' and calm['metrics']['diverged_starts'] == 0
    assert wild['status'] == 'diverged' and wild['metrics']['diverged_starts'] > 0
    assert wild['metrics']['converged'] < 1.0
    for value in wild['metrics'].values():
        assert value is None or (isinstance(value, (int, float)) and math.isfinite(value))
    assert data['recommended']['index'] == 0  # never the diverged pair
