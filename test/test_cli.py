"""Tests of the `unicycle-tracking` command: simulate and bounds, in-process and as a process."""

from __future__ import annotations

import csv
import json
import math
import os
from pathlib import Path
import re
import subprocess
import sys

import numpy as np
import pytest
from scipy.optimize import brentq

from unicycle_tracking.cli import main

REPO = Path(__file__).resolve().parents[1]
HEADER = ('t,x,y,theta,x_r,y_r,theta_r,v,omega,v_r,omega_r,e_x,e_y,e_theta,mu,alpha,D')

CIRCLE = '''\
/**:
  ros__parameters:
    scenario: circle
    dt: 0.01
    duration: 10.0
    profile:
      type: constant_twist
      v: 1.0
      omega: 1.0
    start:
      x: 0.0
      y: 0.0
      theta: 0.0
    gains:
      k_e: 0.5
      k_mu: 3.3
'''


def read_csv(path: Path) -> tuple[str, dict[str, np.ndarray]]:
    """Return the header line and the columns of a CSV written by `simulate`."""
    with path.open(newline='', encoding='utf-8') as stream:
        header = stream.readline().rstrip('\r\n')
        rows = list(csv.reader(stream))
    names = header.split(',')
    data = np.array([[float(value) for value in row] for row in rows])
    return header, {name: data[:, k] for k, name in enumerate(names)}


def test_simulate_curvilinear(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'run.csv'
    assert main(['simulate', 'curvilinear', '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    header, col = read_csv(out)
    assert header == HEADER
    assert len(col['t']) == round(20.0 / 0.01) + 1
    assert col['t'][-1] == pytest.approx(20.0, abs=1e-9)
    # first row: the start pose, q_r(0) = 0, and mu0 = 0.420 from the spec
    assert (col['x'][0], col['y'][0], col['theta'][0]) == (1.2, 1.2, 0.3)
    assert (col['x_r'][0], col['y_r'][0], col['theta_r'][0]) == (0.0, 0.0, 0.0)
    assert col['mu'][0] == pytest.approx(0.420, abs=5e-4)
    # D = v_r - k_e e_x - omega_r e_y = 1.6 - 0.6 = 1 and alpha = atan2(-0.6, 1) by hand
    assert col['D'][0] == pytest.approx(1.0, abs=1e-12)
    assert col['alpha'][0] == pytest.approx(math.atan2(-0.6, 1.0), abs=1e-12)
    # the error columns are (17) of the pose columns
    dx, dy = col['x'] - col['x_r'], col['y'] - col['y_r']
    c, s = np.cos(col['theta_r']), np.sin(col['theta_r'])
    np.testing.assert_allclose(col['e_x'], c * dx + s * dy, atol=1e-12)
    np.testing.assert_allclose(col['e_y'], -s * dx + c * dy, atol=1e-12)
    # the summary's 5 cm settling time is the one the CSV shows (paper: about 8 s)
    found = re.search(r'< 5 cm from (\d+\.\d+) s', printed)
    assert found is not None, printed
    settle = float(found.group(1))
    norm = np.hypot(col['e_x'], col['e_y'])
    last_above = np.flatnonzero(norm >= 0.05)[-1]
    assert settle == pytest.approx(col['t'][last_above + 1], abs=0.005)
    assert 6.0 < settle < 9.0
    assert str(out) in printed


def test_simulate_circle_writes_unwrapped_theta(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    scenario = tmp_path / 'circle.yaml'
    scenario.write_text(CIRCLE, encoding='utf-8')
    out = tmp_path / 'circle.csv'
    assert main(['simulate', str(scenario), '--out', str(out)]) == 0
    assert 'circle: pure simulation' in capsys.readouterr().out
    _, col = read_csv(out)
    assert len(col['t']) == 1001
    # the robot starts on the reference: both headings are omega t = t, never wrapped
    for name in ('theta', 'theta_r'):
        steps = np.diff(col[name])
        assert np.all(steps > 0.0)
        np.testing.assert_allclose(steps, 0.01, atol=1e-9)
        assert col[name].max() > math.pi
        assert col[name][-1] == pytest.approx(10.0, abs=1e-9)
    # on the unit circle about (0, 1)
    np.testing.assert_allclose(np.hypot(col['x'], col['y'] - 1.0), 1.0, atol=1e-9)


def test_simulate_continuous(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'cont.csv'
    code = main(['simulate', 'straight_test1', '--continuous', '--duration', '3.0',
                 '--out', str(out)])
    assert code == 0
    assert 'continuous (DOP853)' in capsys.readouterr().out
    _, col = read_csv(out)
    assert len(col['t']) == 301
    # closed loop (24): mu(t) = mu0 exp(-k_mu t) exactly; mu0 by hand for e(0) = (-1.7, -1.7)
    mu0 = (0.6 - math.atan2(0.85, 2.45)) / 2.0
    assert mu0 == pytest.approx(0.133, abs=5e-4)
    np.testing.assert_allclose(col['mu'], mu0 * np.exp(-3.3 * col['t']), atol=1e-9)


def test_dt_override(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'coarse.csv'
    assert main(['simulate', 'straight_test1', '--dt', '0.05', '--duration', '2.0',
                 '--out', str(out)]) == 0
    assert 'dt = 0.05 s' in capsys.readouterr().out
    _, col = read_csv(out)
    np.testing.assert_allclose(col['t'], np.arange(41) * 0.05, atol=1e-12)


def test_bounds_json(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['bounds', 'curvilinear', '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    rows = {row['key']: row for row in data['rows']}
    # s (51) = v_r_min / sqrt(k_e^2 + omega_r_max^2) with v_r in [1.5, 1.7], |omega_r| <= 0.5
    k_e, k_mu, v_min, v_max, w_max = 0.5, 3.3, 1.5, 1.7, 0.5
    s = v_min / math.hypot(k_e, w_max)
    assert rows['s']['proof'] == pytest.approx(s, abs=1e-4)
    assert rows['s']['proof'] == pytest.approx(2.121, abs=5e-4)
    # (55) as a fixed point m = k_e s / (q1 exp(q2 m / k_mu)), q2 = 2 sqrt(k_e^2 + w_max^2)
    q2 = 2.0 * math.hypot(k_e, w_max)
    for reading, q1 in (('printed', v_max), ('proof', 2.0 * v_max)):
        mu = brentq(lambda m, q1=q1: m - k_e * s / (q1 * math.exp(q2 * m / k_mu)), 0.0, 1.0)
        assert rows['mu0'][reading] == pytest.approx(mu, abs=1e-4)
        # (54) at that delta: ||e(t0)|| < s / delta
        assert rows['e0'][reading] == pytest.approx(s / math.exp(q2 * mu / k_mu), abs=1e-4)
    assert rows['mu0']['printed'] == pytest.approx(0.50, abs=0.005)
    assert rows['e0']['printed'] == pytest.approx(1.71, abs=0.005)
    assert rows['mu0']['proof'] == pytest.approx(0.28, abs=0.005)  # spec: 'about 0.28'
    # the paper's printed values are shown side by side
    assert (rows['s']['paper'], rows['e0']['paper'], rows['mu0']['paper']) == (2.12, 1.71, 0.50)
    # the 4.1 start (mu0 = 0.420) violates the proof's (55) but meets the printed reading
    assert rows['mu0']['start'] == pytest.approx(0.420, abs=5e-4)
    assert rows['mu0']['proof_ok'] is False
    assert rows['mu0']['printed_ok'] is True


def test_bounds_table(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(['bounds', 'straight_test1']) == 0
    text = capsys.readouterr().out
    # straight line, k_e = 0.5: s = 1.6 / 0.5 = 3.2, the paper's value
    line = next(line for line in text.splitlines() if line.strip().startswith('s (51)'))
    assert '3.200' in line


# ---------------------------------------------------------------------------------------
# User errors: one `error:` line on stderr, no traceback, non-zero status.

def assert_user_error(code: int, stderr: str, *phrases: str) -> None:
    assert code != 0
    assert stderr.startswith('error: ')
    assert 'Traceback' not in stderr
    for phrase in phrases:
        assert phrase in stderr


def test_error_unknown_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(['simulate', 'nosuch', '--out', str(tmp_path / 'x.csv')])
    assert_user_error(code, capsys.readouterr().err, "unknown scenario 'nosuch'")
    assert not (tmp_path / 'x.csv').exists()


def test_error_bad_scenario_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / 'bad.yaml'
    bad.write_text(CIRCLE.replace('k_e:', 'ke:'), encoding='utf-8')
    code = main(['bounds', str(bad)])
    assert_user_error(code, capsys.readouterr().err, str(bad), "unknown key 'gains.ke'")


def test_error_output_folder_missing(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'missing' / 'x.csv'
    code = main(['simulate', 'straight_test1', '--out', str(out)])
    assert_user_error(code, capsys.readouterr().err, 'does not exist')
    assert not out.parent.exists()


def test_error_output_is_a_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(['simulate', 'straight_test1', '--duration', '1.0', '--out', str(tmp_path)])
    assert_user_error(code, capsys.readouterr().err, str(tmp_path))


def test_error_bad_override(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code = main(['simulate', 'curvilinear', '--dt', '0', '--out', str(tmp_path / 'x.csv')])
    assert_user_error(code, capsys.readouterr().err, 'dt')


def test_error_in_a_real_process(tmp_path: Path) -> None:
    env = dict(os.environ)
    env['PYTHONPATH'] = os.pathsep.join(filter(None, [str(REPO), env.get('PYTHONPATH')]))
    done = subprocess.run(
        [sys.executable, '-m', 'unicycle_tracking.cli', 'simulate', 'nosuch',
         '--out', str(tmp_path / 'x.csv')],
        cwd=REPO, env=env, capture_output=True, text=True, timeout=120, check=False)
    assert_user_error(done.returncode, done.stderr, "unknown scenario 'nosuch'")
    assert done.returncode == 2
    assert done.stdout == ''


def test_bounds_table_says_an_empty_condition(capsys: pytest.CaptureFixture[str]) -> None:
    """real_base: 2 mu-bound < alpha_max in both readings (a start on the reference too)."""
    assert main(['bounds', 'real_base']) == 0
    out = capsys.readouterr().out
    row = next(line for line in out.splitlines() if 'e_theta(t0)' in line and '<' in line)
    assert row.endswith('NO (empty) / NO (empty)')
    assert 'the bounds' in out and 'guarantee no start for these gains and this envelope, ' \
        'not even e = 0.' in out
    # Every number stands apart from its neighbours, however wide.
    assert re.search(r'\d-\d', row) is None
