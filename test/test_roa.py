"""The region-of-attraction sweep of core/study/roa.py: conditions, volumes, chunks, guarantee."""

from __future__ import annotations

from functools import lru_cache
import json
import math
from pathlib import Path
import random
from typing import Any

import numpy as np
import pytest

from helpers.sims import scenario

from unicycle_tracking.core.errors import ConfigError
from unicycle_tracking.core.law.baselines import LinearCascadeGains
from unicycle_tracking.core.law.bounds import check_start, compute_bounds
from unicycle_tracking.core.law.cascade import cascade_law
from unicycle_tracking.core.sim.batch import BatchReference
from unicycle_tracking.core.sim.pure import StartPose, simulate_sampled
from unicycle_tracking.core.study.roa import (
    READINGS, RoaGrid, RoaResult, RoaSpec, analytic_volume, chunk_starts, default_duration,
    default_grid, flag_bit, ray_sweep, run_chunk, run_sweep, start_flags, start_mu)

SCENARIOS = ('curvilinear', 'straight_test1', 'straight_test2', 'spiral_comparative')


@lru_cache(maxsize=None)
def spec_for(name: str, shape: tuple[int, int, int] = (12, 12, 8), inside: int = 500,
             seed: int = 3, chunk_size: int = 400, duration: float | None = None,
             **options: object) -> RoaSpec:
    sc = scenario(name)
    bounds = tuple(compute_bounds(sc.gains, sc.envelope, q1_factor=f) for f in READINGS)
    grid = default_grid(bounds, shape=shape)
    horizon = duration or default_duration(sc.duration, grid, sc.gains.k_e, 0.01)
    ref = BatchReference.sample(sc.profile, dt=sc.dt, duration=horizon)
    gains = options.pop('gains', sc.gains)
    return RoaSpec.build(ref, gains, sc.gains, sc.envelope, grid,  # type: ignore[arg-type]
                         inside=inside, seed=seed, chunk_size=chunk_size, **options)


@pytest.mark.parametrize('name', SCENARIOS)
def test_start_flags_agree_with_the_scalar_checks(name: str) -> None:
    sc = scenario(name)
    ref = sc.profile.sample(0.0)
    bounds = [compute_bounds(sc.gains, sc.envelope, q1_factor=f) for f in READINGS]
    rng = random.Random(11)
    scale = 2.0 * bounds[0].e0_bound
    e0 = np.array([[rng.uniform(-scale, scale), rng.uniform(-scale, scale),
                    rng.uniform(-math.pi, math.pi)] for _ in range(400)])
    flags = start_flags(e0, sc.gains, ref.v, ref.omega, bounds)
    mu = start_mu(e0, sc.gains, ref.v, ref.omega)
    for i, (e_x, e_y, e_theta) in enumerate(e0):
        out = cascade_law(e_x, e_y, e_theta, ref.v, ref.omega, ref.dv, ref.domega,
                          sc.gains.k_e, sc.gains.k_mu)
        assert mu[i] == pytest.approx(out.mu, abs=1e-12)
        for factor, report in zip(READINGS, bounds):
            check = check_start(report, e_x, e_y, e_theta, out.mu)
            for condition, ok in (('e0', check.e0_ok), ('mu0', check.mu0_ok),
                                  ('e_theta0', check.e_theta0_ok)):
                assert bool(flags[i] & flag_bit(factor, condition)) == ok, (i, condition)


@pytest.mark.parametrize('name', ['curvilinear', 'straight_test1'])
def test_analytic_volume_matches_a_count_on_a_fine_grid(name: str) -> None:
    sc = scenario(name)
    ref = sc.profile.sample(0.0)
    for factor in READINGS:
        report = compute_bounds(sc.gains, sc.envelope, q1_factor=factor)
        grid = default_grid([report], scale=1.05, shape=(96, 96, 96))
        e0 = grid.points(0, grid.size)
        flags = start_flags(e0, sc.gains, ref.v, ref.omega, [report, report])
        both = flag_bit(READINGS[0], 'e0') | flag_bit(READINGS[0], 'mu0')
        counted = np.count_nonzero((flags & both) == both) * grid.cell_volume
        assert counted == pytest.approx(analytic_volume(report), rel=0.02)


def test_grid_cells_and_validation() -> None:
    grid = RoaGrid((-1.0, -2.0, -math.pi), (1.0, 2.0, math.pi), (2, 4, 3))
    assert grid.size == 24
    assert grid.volume == pytest.approx(2 * 4 * 2 * math.pi)
    assert grid.cell_volume * grid.size == pytest.approx(grid.volume)
    np.testing.assert_allclose(grid.axis(0), [-0.5, 0.5])
    pts = grid.points(0, grid.size)
    assert pts.shape == (24, 3)
    # C order: e_theta0 varies fastest, then e_y0.
    np.testing.assert_allclose(pts[1] - pts[0], [0.0, 0.0, 2 * math.pi / 3])
    np.testing.assert_allclose(pts[3] - pts[0], [0.0, 1.0, 0.0])
    np.testing.assert_array_equal(grid.points(5, 9), pts[5:9])
    for lo, hi, shape, message in [
        ((1.0, 0.0, 0.0), (0.0, 1.0, 1.0), (2, 2, 2), 'e0 range needs finite lo < hi'),
        ((0.0, 0.0, -4.0), (1.0, 1.0, 1.0), (2, 2, 2), 'e_theta range must lie in'),
        ((0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (2, 0, 2), 'counts must be integers >= 1'),
    ]:
        with pytest.raises(ConfigError, match=message):
            RoaGrid(lo, hi, shape)  # type: ignore[arg-type]


def test_chunks_are_independent_and_seedable() -> None:
    spec = spec_for('curvilinear', duration=3.0)
    assert spec.grid_chunks == 3 and spec.inside_chunks == 2 and spec.chunks == 5
    whole = run_sweep(spec)
    # Any order, each chunk alone: the same result.
    order = [3, 0, 4, 2, 1]
    shuffled = RoaResult.combine(spec, [run_chunk(spec, i) for i in order])
    for family in ('grid', 'inside'):
        for key, value in getattr(whole, family).items():
            np.testing.assert_array_equal(getattr(shuffled, family)[key], value)
    assert len(whole.grid['e0']) == spec.grid.size and len(whole.inside['e0']) == 500
    np.testing.assert_array_equal(whole.grid['e0'], spec.grid.points(0, spec.grid.size))
    # The inside starts of a chunk depend on (seed, index) only.
    a = chunk_starts(spec, 3)[2]
    np.testing.assert_array_equal(a, chunk_starts(spec, 3)[2])
    assert not np.array_equal(a, chunk_starts(spec_for('curvilinear', seed=4, duration=3.0),
                                              3)[2])
    assert not np.array_equal(a[:100], chunk_starts(spec, 4)[2][:100])
    with pytest.raises(ConfigError, match='given twice'):
        RoaResult.combine(spec, [run_chunk(spec, 0), run_chunk(spec, 0)])
    with pytest.raises(ConfigError, match='1 chunk\\(s\\) missing, the first is 2'):
        RoaResult.combine(spec, [run_chunk(spec, i) for i in (0, 1, 3, 4)])
    with pytest.raises(ConfigError, match='outside 0..4'):
        run_chunk(spec, 5)


def test_inside_starts_lie_in_an_analytic_region_and_fill_it() -> None:
    spec = spec_for('straight_test1', inside=4000, chunk_size=4000, duration=1.0)
    e0 = chunk_starts(spec, spec.grid_chunks)[2]
    assert len(e0) == 4000
    _, _, _, v_r0, omega_r0 = spec.reference_start
    flags = start_flags(e0, spec.cascade, v_r0, omega_r0, spec.bounds)
    regions = [((flags & flag_bit(f, 'e0')) != 0) & ((flags & flag_bit(f, 'mu0')) != 0)
               for f in READINGS]
    assert np.all(regions[0] | regions[1])
    # Uniform: the share in each region is its volume over the union's (the union's volume
    # is V1 + V2 - V12; V12 is the cylinder of the smaller radius and mu bound).
    v = [analytic_volume(report) for report in spec.bounds]
    b = spec.bounds
    v12 = math.pi * min(r.e0_bound for r in b) ** 2 * 4 * min(r.mu0_bound for r in b)
    union = v[0] + v[1] - v12
    for region, volume in zip(regions, v):
        assert region.mean() == pytest.approx(volume / union, abs=0.03)


@pytest.mark.parametrize('name', SCENARIOS)
def test_every_start_in_the_analytic_region_converges(name: str) -> None:
    # The guarantee: from (54) and (55) (either reading) the run converges, with ||e|| < s
    # and D > 0 throughout. 1024 grid cells plus 1500 random starts inside the regions.
    spec = spec_for(name, shape=(16, 16, 4), inside=1500, chunk_size=4096)
    result = run_sweep(spec)
    summary = result.summary()
    for factor in READINGS:
        region = summary['readings'][f'q1_factor_{factor:g}']['region']
        assert region['starts'] > 500
        assert region['share_converged'] == 1.0, region['failures']
        assert region['share_run_time_conditions_held'] == 1.0
    # Spot check one inside start against the pure simulator.
    e0 = result.inside['e0'][7]
    x_r, y_r, theta_r, _, _ = spec.reference_start
    c, s = math.cos(theta_r), math.sin(theta_r)
    start = StartPose(x_r + c * e0[0] - s * e0[1], y_r + s * e0[0] + c * e0[1],
                      theta_r + e0[2])
    sc = scenario(name)
    run = simulate_sampled(sc.profile, sc.gains, start, dt=sc.dt,
                           duration=float(spec.reference.t[-1]))
    assert run.e_norm[-1] == pytest.approx(result.inside['final_e'][7], abs=1e-9)
    assert run.e_norm.max() == pytest.approx(result.inside['max_e'][7], abs=1e-9)


def test_linear_cascade_region_on_a_straight_line_is_thin() -> None:
    # linear_cascade leaves y_e where theta_e and x_e have died out: on the straight line
    # almost no start converges, so the sweep must report failures inside the region.
    spec = spec_for('straight_test1', shape=(10, 10, 4), inside=300, chunk_size=1000,
                    gains=LinearCascadeGains(3.3, 1.0, 0.0))
    summary = run_sweep(spec).summary()
    region = summary['readings']['q1_factor_1']['region']
    assert region['share_converged'] < 0.1
    assert region['failures'] and region['failures'][0]['final_e'] > 0.01
    # D is the cascade law's: it is not defined for the baseline, so never "held".
    assert region['run_time_conditions_held'] == 0


def test_rays_on_a_straight_line() -> None:
    spec = spec_for('straight_test1', shape=(4, 4, 2), inside=0, duration=20.0)
    rays = ray_sweep(spec, directions=4, count=60)
    s = spec.bounds[0].s
    for ray in rays:
        # ||e|| < s must hold at t0 already: the held radius cannot pass s.
        assert ray['largest_held'] < s
        assert ray['largest_converged'] >= ray['largest_held']
    # phi = 0, e_theta0 = 0, omega_r = 0: alpha0 = atan2(0, v_r - k_e r) = 0 = e_theta0 while
    # r < v_r / k_e, so mu0 = 0 and only (54) limits the ray: the analytic radius is the
    # largest sample radius below e0_bound.
    radii = np.geomspace(rays[0]['r_min'], rays[0]['r_max'], 60)
    for factor, report in zip(READINGS, spec.bounds):
        want = radii[radii < report.e0_bound].max()
        assert rays[0]['analytic'][f'q1_factor_{factor:g}'] == pytest.approx(want)


def test_default_duration_and_grid() -> None:
    sc = scenario('straight_test2')
    bounds = [compute_bounds(sc.gains, sc.envelope, q1_factor=f) for f in READINGS]
    grid = default_grid(bounds)
    assert grid.size >= 100_000
    half = 3.0 * max(b.e0_bound for b in bounds)
    assert grid.hi[0] == pytest.approx(half) and grid.lo[2] == -math.pi
    far = math.hypot(half, half)
    want = (math.log(far / 0.01) + 2.0) / 0.2
    assert default_duration(sc.duration, grid, 0.2, 0.01) == 5 * math.ceil(want / 5)
    assert default_duration(100.0, grid, 0.2, 0.01) == 100.0


def roa_json(capsys: pytest.CaptureFixture[str], *args: str) -> dict[str, Any]:
    from unicycle_tracking.cli import main

    assert main(['roa', *args, '--json', '--quiet', '--workers', '1']) == 0
    data: dict[str, Any] = json.loads(capsys.readouterr().out)
    return data


def test_roa_command_json_and_figure(tmp_path: Path, capsys: pytest.CaptureFixture[str]
                                     ) -> None:
    data = roa_json(capsys, 'straight_test1', '--grid', '8,8,4', '--inside', '300',
                    '--rays', '2', '--plots', str(tmp_path))
    assert data['scenario'] == 'straight_test1' and data['law'] == 'cascade'
    assert data['grid']['shape'] == [8, 8, 4] and data['grid']['starts'] == 256
    assert data['inside'] == {'starts': 300, 'seed': 0}
    assert data['duration'] == 20.0 and data['steps'] == 2000
    for key in ('q1_factor_1', 'q1_factor_2'):
        reading = data['readings'][key]
        assert reading['region']['share_converged'] == 1.0
        assert reading['analytic_volume'] == pytest.approx(analytic_volume(
            compute_bounds(scenario('straight_test1').gains, scenario('straight_test1').envelope,
                           q1_factor=float(key[-1]))))
    assert len(data['rays']) == 2 and data['timing']['starts'] == 556
    figure = Path(data['figure'])
    assert figure.parent == tmp_path and figure.read_bytes()[:4] == b'\x89PNG'


def test_roa_of_a_baseline_law(capsys: pytest.CaptureFixture[str]) -> None:
    data = roa_json(capsys, 'straight_test1', '--law', 'linear_cascade', '--grid', '6,6,2',
                    '--inside', '100', '--rays', '1')
    assert data['law'] == 'linear_cascade'
    assert data['gains'] == {'c1': 3.3, 'c2': 1.0, 'c3': 0.0}
    assert data['readings']['q1_factor_1']['region']['share_converged'] < 0.5


@pytest.mark.parametrize('args, message', [
    (['--grid', '8,8'], "error: --grid '8,8': give three integers >= 1"),
    (['--grid', 'a,b,c'], "error: --grid 'a,b,c': give three integers NX,NY,NTHETA"),
    (['--inside', '-1'], 'error: --inside must be >= 0, got -1'),
    (['--scale', '0'], 'error: grid scale must be finite and > 0, got 0.0'),
    (['--workers', '0'], 'error: --workers must be >= 1, got 0'),
    (['--seed', '-1'], 'error: --seed must be >= 0, got -1'),
    (['--horizon', '0'], 'error: --horizon must be finite and at least dt = 0.01 s'),
    # Too short for the smallest ray (k_e = 0.5: ln(0.126 / 0.01) + 2 over k_e = 9.1 s).
    (['--horizon', '8', '--grid', '4,4,2', '--inside', '0', '--quiet'],
     'error: the horizon (8 s) is too short for the rays: from the smallest radius, 0.126 m, '
     'a run needs about 9.1 s at k_e = 0.5 to converge below 0.01 m; give --horizon 10 or '
     'more'),
    (['--law', 'pid'], None),
])
def test_roa_bad_input(args: list[str], message: str | None,
                       capsys: pytest.CaptureFixture[str]) -> None:
    from unicycle_tracking.cli import main

    if message is None:  # argparse's own choices check: usage and exit 2
        with pytest.raises(SystemExit) as info:
            main(['roa', 'straight_test1', *args])
        assert info.value.code == 2 and "invalid choice: 'pid'" in capsys.readouterr().err
        return
    assert main(['roa', 'straight_test1', *args]) == 2
    err = capsys.readouterr().err
    assert err.startswith(message) and err.count('\n') == 1


def test_reachable_radius_does_not_overflow_on_long_horizons() -> None:
    from unicycle_tracking.core.study.roa import reachable_radius

    assert reachable_radius(10.0, 0.5, 0.01) == pytest.approx(0.01 * math.exp(3.0))
    assert math.isfinite(reachable_radius(1500.0, 0.5, 0.01))  # k_e T = 750: exp overflowed
    assert reachable_radius(1e6, 0.5, 0.01) == reachable_radius(1500.0, 0.5, 0.01)


def test_roa_of_a_trajectory_file_stays_within_the_file(tmp_path: Path,
                                                        capsys: pytest.CaptureFixture[str]
                                                        ) -> None:
    """The default horizon (the far corner's) is longer than a 10 s file: capped at its end."""
    from unicycle_tracking.cli import main

    (tmp_path / 'line.csv').write_text('t,x,y,theta\n' + ''.join(
        f'{0.5 * k:g},{0.5 * k:g},0,0\n' for k in range(21)))
    path = tmp_path / 'line.yaml'
    path.write_text('/**:\n  ros__parameters:\n    dt: 0.01\n    duration: 10.0\n'
                    '    profile: {type: file, path: line.csv}\n')
    assert main(['roa', str(path), '--grid', '4,4,2', '--inside', '10', '--quiet',
                 '--workers', '1', '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['duration'] == pytest.approx(10.0)
    assert main(['roa', str(path), '--grid', '4,4,2', '--horizon', '20']) == 2
    assert capsys.readouterr().err == ('error: --horizon 20 s is longer than the trajectory '
                                       'file is used for (duration 10 s, of 10 s in the '
                                       'file): raise duration\n')
