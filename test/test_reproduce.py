"""`unicycle-tracking reproduce --quick` through the real node stack: report, claims, figures."""

from __future__ import annotations

import json
from pathlib import Path
import re

import numpy as np
import pytest

pytest.importorskip('rclpy')

from unicycle_tracking.analysis.plots import FIGURES  # noqa: E402
from unicycle_tracking.analysis.reproduce import reproduce  # noqa: E402
from unicycle_tracking.analysis.reproduce.result import (  # noqa: E402
    QUICK_DURATION,
    SCENARIOS,
    VERDICTS,
    ReproduceError,
)
from unicycle_tracking.cli import main  # noqa: E402
from unicycle_tracking.core.params.scenario import load_scenario  # noqa: E402
from unicycle_tracking.core.sim.pure import simulate_sampled  # noqa: E402

pytestmark = pytest.mark.ros

CLAIMS = ('settle_4.1', 'speed_dip', 'settle_test1', 'slower_test2', 'decay_rate',
          'region_test2', 'settle_4.3', 'below_bounds', 'bound_numbers')


@pytest.fixture(scope='module')
def quick(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp('reproduce')
    assert main(['reproduce', '--out', str(out), '--quick']) == 0
    return out


def test_report_has_every_claim_with_a_verdict(quick: Path) -> None:
    report = (quick / 'REPORT.md').read_text()
    rows = [line for line in report.splitlines() if re.match(r'\| \d+ \|', line)]
    assert len(rows) == len(CLAIMS)
    for row in rows:
        verdict = re.search(r'\*\*(\w+)\*\*', row)
        assert verdict is not None and verdict.group(1) in VERDICTS, row
    data = json.loads((quick / 'reproduce.json').read_text())
    assert [c['key'] for c in data['claims']] == list(CLAIMS)
    verdicts = {c['key']: c['verdict'] for c in data['claims']}
    # What a quick run can and cannot tell.
    assert verdicts['speed_dip'] == 'agrees'
    assert verdicts['settle_4.3'] == 'agrees'  # 5 s is enough: < 1 cm from about 3.3 s
    assert verdicts['settle_4.1'] == verdicts['slower_test2'] == 'inconclusive'
    assert verdicts['below_bounds'] == 'agrees'
    assert verdicts['region_test2'] == 'partly'  # e0 bound larger, mu0 bound smaller
    assert verdicts['bound_numbers'] == 'partly'
    for needle in ('"It takes about 8 s', 'approximately 4 s', 'a little more than two times',
                   'ahead of the virtual robot', 'q1 = v_r,max', 'no single delta',
                   '**Quick mode**'):
        assert needle in report, needle


def test_beyond_the_paper(quick: Path) -> None:
    # The comparative claims: 4.3 against the linear cascaded law, the straight lines, and
    # the region of attraction (quick: a small grid, full horizons, so these still decide).
    data = json.loads((quick / 'reproduce.json').read_text())
    verdicts = {c['key']: c['verdict'] for c in data['beyond']}
    assert list(verdicts) == ['compare_4.3', 'straight_lines', 'roa_guarantee',
                              'roa_test2_larger']
    assert set(verdicts.values()) == {'agrees'}, verdicts
    laws = data['comparisons']['straight_test1']['laws']
    assert laws['cascade']['metrics']['converged'] is True
    assert laws['linear_cascade']['metrics']['converged'] is False
    for name in SCENARIOS:
        region = data['roa'][name]['readings']['q1_factor_1']['region']
        assert region['starts'] > 0 and region['share_converged'] == 1.0
    report = (quick / 'REPORT.md').read_text()
    assert '## Beyond the paper' in report and '| B4 |' in report


def test_figures_exist_and_are_linked(quick: Path) -> None:
    report = (quick / 'REPORT.md').read_text()
    links = re.findall(r'!\[[^\]]*\]\(([^)]+)\)', report)
    # The paper's figures, then beyond it: 3 comparison figures for 3 scenarios, 4 regions.
    assert len(links) == len(SCENARIOS) * len(FIGURES) + 3 * 3 + len(SCENARIOS)
    for link in links:
        assert not Path(link).is_absolute()
        assert (quick / link).read_bytes()[:8] == b'\x89PNG\r\n\x1a\n', link


def test_bags_are_recorded_and_match_the_pure_simulator(quick: Path) -> None:
    data = json.loads((quick / 'reproduce.json').read_text())
    for name in SCENARIOS:
        bag = quick / 'bags' / name
        assert (bag / 'metadata.yaml').exists()
        assert (quick / 'bags' / f'{name}.logs' / 'run.json').exists()
        insp = data['inspections'][name]
        sc = load_scenario(name, duration=QUICK_DURATION[name])
        sim = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt, duration=sc.duration)
        assert insp['tracking']['samples'] == len(sim.t)
        assert insp['tracking']['max_e'] == pytest.approx(float(np.hypot(sim.e_x, sim.e_y).max()),
                                                          abs=1e-9)
        assert insp['tracking']['min_D'] == pytest.approx(float(sim.D.min()), abs=1e-9)
        assert insp['health']['lockstep']['missed_steps'] == 0
        assert insp['mode'] == 'lockstep'
    spiral = data['inspections']['spiral_comparative']['tracking']
    assert 3.0 < spiral['settle_1cm'] < 4.0


def test_an_earlier_reproduction_is_not_overwritten(quick: Path) -> None:
    with pytest.raises(ReproduceError, match='earlier reproduction'):
        reproduce(quick, quick=True)
