"""Tests of scenario loading: the shipped paper scenarios, overrides and every bad file."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from unicycle_tracking.core.errors import ScenarioError
from unicycle_tracking.core.params.scenario import load_scenario
from unicycle_tracking.core.reference.constant import ConstantTwist
from unicycle_tracking.core.reference.figure_eight import FigureEight
from unicycle_tracking.core.reference.spline import TrajectoryFile
from unicycle_tracking.core.reference.terms import TermsProfile
from unicycle_tracking.core.sim.pure import simulate_sampled

CONFIG = Path(__file__).resolve().parents[1] / 'config'


def spec_mu0(e_x: float, e_y: float, e_theta: float, v_r: float, omega_r: float,
             k_e: float) -> float:
    """mu0 from docs/control_law.md by hand: D, N, alpha = atan2(N, D), mu = wrap(e_th - a) / 2."""
    d = v_r - k_e * e_x - omega_r * e_y
    n = omega_r * e_x - k_e * e_y
    return math.remainder(e_theta - math.atan2(n, d), 2 * math.pi) / 2


# name: (k_e, k_mu, start pose, dt, profile type, v_r(t), omega_r(t), theta_r(t),
#        mu0 printed in the spec or None), all from docs/control_law.md's scenario table
SPEC = {
    'curvilinear': (0.5, 3.3, (1.2, 1.2, 0.3), 0.01, TermsProfile,
                    lambda t: 1.6 - 0.1 * math.sin(t), lambda t: 0.5 * math.sin(0.25 * t),
                    lambda t: 2.0 * (1.0 - math.cos(0.25 * t)), 0.420),
    'straight_test1': (0.5, 3.3, (-1.7, -1.7, 0.6), 0.01, ConstantTwist,
                       lambda t: 1.6, lambda t: 0.0, lambda t: 0.0, 0.133),
    'straight_test2': (0.2, 0.7, (-4.5, -4.5, 0.6), 0.01, ConstantTwist,
                       lambda t: 1.6, lambda t: 0.0, lambda t: 0.0, 0.127),
    'spiral_comparative': (1.4, 3.3, (0.4, 0.3, 1.0), 0.01, TermsProfile,
                           lambda t: 1.0 - t / (t + 5.0), lambda t: 1.2 + 1.0 / (t + 5.0),
                           lambda t: 1.0 + 1.2 * t + math.log((t + 5.0) / 5.0), None),
}


@pytest.mark.parametrize('name', sorted(SPEC))
@pytest.mark.parametrize('by', ['name', 'path'])
def test_shipped_scenario_matches_spec(name: str, by: str) -> None:
    k_e, k_mu, start, dt, kind, v_r, omega_r, theta_r, mu0 = SPEC[name]
    path = CONFIG / f'{name}.yaml'
    scenario = load_scenario(name if by == 'name' else path)
    assert Path(scenario.source).resolve() == path.resolve()
    assert scenario.name == name
    assert (scenario.gains.k_e, scenario.gains.k_mu) == (k_e, k_mu)
    assert (scenario.start.x, scenario.start.y, scenario.start.theta) == start
    assert scenario.dt == dt
    assert isinstance(scenario.profile, kind)
    for t in (0.0, 1.0):
        ref = scenario.profile.sample(t)
        assert ref.v == pytest.approx(v_r(t), abs=1e-14)
        assert ref.omega == pytest.approx(omega_r(t), abs=1e-14)
        assert ref.theta == pytest.approx(theta_r(t), abs=1e-12)
    ref = scenario.profile.sample(0.0)
    assert (ref.x, ref.y) == (0.0, 0.0)
    if mu0 is not None:
        # q_r(0) = 0, so the start pose is e(0); mu0 agrees with the spec's printed value
        e_x, e_y, e_theta = start
        assert spec_mu0(e_x, e_y, e_theta, ref.v, ref.omega, k_e) == pytest.approx(
            mu0, abs=5e-4)


def test_shipped_envelopes() -> None:
    curvilinear = load_scenario('curvilinear').envelope
    assert (curvilinear.v_r_min, curvilinear.v_r_max, curvilinear.omega_r_max) == (
        pytest.approx(1.5, abs=1e-4), pytest.approx(1.7, abs=1e-4), pytest.approx(0.5, abs=1e-4))
    straight = load_scenario('straight_test1').envelope
    assert (straight.v_r_min, straight.v_r_max, straight.omega_r_max) == (1.6, 1.6, 0.0)
    spiral = load_scenario('spiral_comparative')
    # v_r = 5/(t + 5) falls to 5/(T + 5) at the end; omega_r is largest at t = 0 (1.2 + 1/5)
    end = spiral.duration
    assert spiral.envelope.v_r_min == pytest.approx(5.0 / (end + 5.0), abs=1e-12)
    assert spiral.envelope.v_r_max == pytest.approx(1.0, abs=1e-12)
    assert spiral.envelope.omega_r_max == pytest.approx(1.4, abs=1e-12)


def test_bounds_of_curvilinear_s() -> None:
    # (51): s = v_r_min / sqrt(k_e^2 + omega_r_max^2) = 1.5 / sqrt(0.5) = 2.1213
    assert load_scenario('curvilinear').bounds().s == pytest.approx(1.5 / math.sqrt(0.5),
                                                                    abs=1e-4)


# ---------------------------------------------------------------------------------------
# Overrides.

def test_override_replaces_a_parameter() -> None:
    scenario = load_scenario('curvilinear', **{'gains.k_e': 0.4})
    assert scenario.gains.k_e == 0.4
    assert scenario.gains.k_mu == 3.3
    assert load_scenario('curvilinear', gains__k_mu=2.0).gains.k_mu == 2.0
    # the override changes what depends on it: s = 1.5 / sqrt(0.4^2 + 0.5^2)
    assert scenario.bounds().s == pytest.approx(1.5 / math.hypot(0.4, 0.5), abs=1e-4)


def test_unknown_or_badly_typed_override_is_rejected() -> None:
    with pytest.raises(ScenarioError, match=r"unknown parameter 'gains.k_ee'.*did you mean "
                                            r"'gains.k_e'"):
        load_scenario('curvilinear', **{'gains.k_ee': 0.4})
    with pytest.raises(ScenarioError, match='gains.k_e: expected a float'):
        load_scenario('curvilinear', **{'gains.k_e': 1})


# ---------------------------------------------------------------------------------------
# Bad files.

GOOD = '''\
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
      x: 0.5
      y: 0.0
      theta: 0.0
    gains:
      k_e: 0.5
      k_mu: 3.3
'''

TERMS = GOOD.replace('''      type: constant_twist
      v: 1.0
      omega: 1.0
''', '''      type: terms
      v_r:
        constant: 1.0
        sin_amplitude: [0.1, 0.2]
        sin_frequency: [1.0]
''')


def write(tmp_path: Path, text: str, name: str = 'scenario.yaml') -> Path:
    path = tmp_path / name
    path.write_text(text, encoding='utf-8')
    return path


def test_good_file_loads(tmp_path: Path) -> None:
    scenario = load_scenario(write(tmp_path, GOOD))
    assert scenario.name == 'circle'
    assert scenario.profile.sample(math.pi).y == pytest.approx(2.0, abs=1e-12)  # radius 1


BAD_FILES = {
    'unknown-section': (GOOD + 'planner:\n  ros__parameters:\n    dt: 0.01\n',
                        ["unknown section 'planner'"]),
    'unknown-key': (GOOD.replace('k_mu:', 'k_muu:'),
                    ["unknown key 'gains.k_muu'", "did you mean 'gains.k_mu'?"]),
    'int-for-float': (GOOD.replace('dt: 0.01', 'dt: 1'),
                      ['dt: expected a float, got int 1', 'write 1.0']),
    'nan-gain': (GOOD.replace('k_e: 0.5', 'k_e: .nan'), ['gains.k_e', 'finite']),
    'k_e-zero': (GOOD.replace('k_e: 0.5', 'k_e: 0.0'), ['k_e', '> 0']),
    'k_mu-zero': (GOOD.replace('k_mu: 3.3', 'k_mu: 0.0'), ['k_mu', '> 0']),
    'k_e-negative': (GOOD.replace('k_e: 0.5', 'k_e: -0.5'), ['gains.k_e', '-0.5']),
    'k_mu-negative': (GOOD.replace('k_mu: 3.3', 'k_mu: -3.3'), ['gains.k_mu', '-3.3']),
    'sin-lengths': (TERMS, ['profile.v_r.sin_amplitude', 'equal lengths', '2, 1']),
    'node-conflict': (GOOD + 'tracking_controller:\n  ros__parameters:\n    duration: 5.0\n'
                      'reference_generator:\n  ros__parameters:\n    duration: 6.0\n',
                      ['duration is 10.0 in /** but 5.0 in tracking_controller']),
    'stray-profile-key': (GOOD.replace('omega: 1.0', 'omega: 1.0\n      period: 30.0'),
                          ['profile.period does not apply to profile.type constant_twist']),
    'bad-profile-type': (GOOD.replace('type: constant_twist', 'type: spline'),
                         ["'spline' is not one of"]),
    'empty': ('', ['a scenario is a ROS 2 parameter file']),
    'comments-only': ('# nothing here\n', ['a scenario is a ROS 2 parameter file']),
    'no-ros-parameters': ('/**:\n  params:\n    dt: 0.01\n',
                          ['must hold exactly ros__parameters']),
    'empty-file-path': (GOOD.replace('''      type: constant_twist
      v: 1.0
      omega: 1.0
''', '''      type: file
      path: ''
'''), ['profile.path is required']),
}


@pytest.mark.parametrize('case', sorted(BAD_FILES))
def test_bad_file_is_rejected_with_file_and_problem(case: str, tmp_path: Path) -> None:
    text, phrases = BAD_FILES[case]
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(str(path))
    for phrase in phrases:
        assert phrase in message


def test_malformed_yaml_gives_the_line(tmp_path: Path) -> None:
    lines = GOOD.splitlines()
    assert lines[7] == '      v: 1.0'
    lines[7] = '      v: 1.0: 2.0'  # 'mapping values are not allowed here', on line 8
    path = write(tmp_path, '\n'.join(lines) + '\n')
    with pytest.raises(ScenarioError, match=r'not valid YAML at line 8, column \d+') as info:
        load_scenario(path)
    assert str(info.value).startswith(str(path))


def test_missing_file(tmp_path: Path) -> None:
    path = tmp_path / 'absent.yaml'
    with pytest.raises(ScenarioError, match='no such scenario file') as info:
        load_scenario(path)
    assert str(path) in str(info.value)


def test_unknown_scenario_name() -> None:
    with pytest.raises(ScenarioError, match=r"unknown scenario 'nosuch'.*curvilinear"):
        load_scenario('nosuch')


def test_same_value_in_two_node_sections_is_fine(tmp_path: Path) -> None:
    text = GOOD + ('tracking_controller:\n  ros__parameters:\n    duration: 10.0\n'
                   'reference_generator:\n  ros__parameters:\n    duration: 10.0\n')
    assert load_scenario(write(tmp_path, text)).duration == 10.0


@pytest.mark.parametrize('section, key, message', [
    # A node reads its section and /** only: gains under the plant would change nothing in
    # `run` while simulate, which merges the sections, used them.
    ('kinematic_plant', 'gains: {k_e: 2.0}', 'kinematic_plant: gains.k_e is not a parameter '
     'of kinematic_plant, which would ignore it; reference_generator and tracking_controller '
     'read it: put it under /** or their sections'),
    ('tracking_controller', 'start: {x: -1.0}', 'tracking_controller: start.x is not a '
     'parameter of tracking_controller, which would ignore it; kinematic_plant and '
     'diff_drive_base read it: put it under /** or their sections'),
    ('recorder', 'duration: 10.0', 'recorder: duration is not a parameter of recorder'),
])
def test_a_key_in_the_section_of_a_node_that_does_not_read_it_is_refused(
        tmp_path: Path, section: str, key: str, message: str) -> None:
    text = GOOD + f'{section}:\n  ros__parameters:\n    {key}\n'
    with pytest.raises(ScenarioError) as info:
        load_scenario(write(tmp_path, text))
    assert message in str(info.value)


def test_a_nodes_own_keys_in_its_section_load(tmp_path: Path) -> None:
    base = GOOD.split('    start:')[0]  # no start and no gains in /**
    text = base + ('tracking_controller:\n  ros__parameters:\n    gains: {k_e: 0.7}\n'
                   'kinematic_plant:\n  ros__parameters:\n    start: {x: -1.0}\n')
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.gains.k_e == 0.7 and scenario.start.x == -1.0


# ---------------------------------------------------------------------------------------
# A trajectory-file scenario, with the CSV path relative to the YAML.

FIGURE_EIGHT = FigureEight(2.0, 1.0, 30.0)

FILE_SCENARIO = '''\
/**:
  ros__parameters:
    scenario: from_file
    dt: 0.02
    duration: 30.0
    profile:
      type: file
      path: data/eight.csv
    start:
      x: 0.3
      y: -0.2
      theta: 0.9
    gains:
      k_e: 0.6
      k_mu: 3.0
'''


def test_file_profile_scenario_loads_and_simulates(tmp_path: Path,
                                                   monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / 'data').mkdir()
    lines = ['t,x,y,theta']
    for t in np.linspace(0.0, 30.0, 400):
        ref = FIGURE_EIGHT.sample(float(t))
        lines.append(f'{ref.t!r},{ref.x!r},{ref.y!r},{ref.theta!r}')
    (tmp_path / 'data' / 'eight.csv').write_text('\n'.join(lines) + '\n', encoding='utf-8')
    path = write(tmp_path, FILE_SCENARIO)
    elsewhere = tmp_path / 'elsewhere'
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)  # the CSV path is relative to the YAML, not the cwd

    scenario = load_scenario(path)
    assert isinstance(scenario.profile, TrajectoryFile)
    # v_r of the figure-eight: |(a w cos wt, 2 b w cos 2wt)|, w = 2 pi / 30, over one period
    w = 2 * math.pi / 30.0
    grid = np.linspace(0.0, 30.0, 30001)
    speed = np.hypot(2.0 * w * np.cos(w * grid), 2.0 * w * np.cos(2 * w * grid))
    assert scenario.envelope.v_r_min == pytest.approx(speed.min(), abs=1e-5)
    assert scenario.envelope.v_r_max == pytest.approx(speed.max(), abs=1e-5)

    result = simulate_sampled(scenario.profile, scenario.gains, scenario.start,
                              dt=scenario.dt, duration=scenario.duration)
    assert len(result.t) == 1501
    # the reference the loop saw is the figure-eight
    for k in range(0, 1501, 150):
        truth = FIGURE_EIGHT.sample(float(result.t[k]))
        assert result.x_r[k] == pytest.approx(truth.x, abs=1e-8)
        assert result.y_r[k] == pytest.approx(truth.y, abs=1e-8)
    # and the robot, started 0.36 m away, converges onto it (||e|| ~ e^(-k_e t) asymptotically)
    assert result.e_norm[0] == pytest.approx(math.hypot(0.3, 0.2), abs=1e-12)
    assert result.e_norm[-1] < 1e-3
    assert np.all(result.D > 0.0)


def test_file_scenario_longer_than_the_file_is_rejected(tmp_path: Path) -> None:
    (tmp_path / 'data').mkdir()
    lines = ['t,x,y,theta']
    for t in np.linspace(0.0, 30.0, 200):
        ref = FIGURE_EIGHT.sample(float(t))
        lines.append(f'{ref.t!r},{ref.x!r},{ref.y!r},{ref.theta!r}')
    (tmp_path / 'data' / 'eight.csv').write_text('\n'.join(lines) + '\n', encoding='utf-8')
    path = write(tmp_path, FILE_SCENARIO.replace('duration: 30.0', 'duration: 40.0'))
    with pytest.raises(ScenarioError, match='longer than the trajectory file'):
        load_scenario(path)


def test_file_scenario_with_missing_csv(tmp_path: Path) -> None:
    path = write(tmp_path, FILE_SCENARIO)
    with pytest.raises(ScenarioError, match='cannot read the trajectory file') as info:
        load_scenario(path)
    assert str(info.value).startswith(str(path))
    assert str(tmp_path / 'data' / 'eight.csv') in str(info.value)
