"""Fault suite: scenario files read as ROS reads them, duplicate keys, and huge durations."""

from __future__ import annotations

import json
import math
from pathlib import Path
import re
import subprocess
import sys
import textwrap
from typing import Any

import numpy as np
import pytest

from unicycle_tracking.core.errors import ProfileError, ScenarioError
from unicycle_tracking.core.paramfile import parse_parameter_yaml, ros_scalar
from unicycle_tracking.core.params.scenario import load_scenario
from unicycle_tracking.core.reference.figure_eight import FigureEight
from unicycle_tracking.core.reference.spline import TrajectoryFile
from unicycle_tracking.core.reference.terms import Rational, Sinusoid, TermsProfile, TimeSeries

SCENARIO = '''\
/**:
  ros__parameters:
    scenario: faults
    dt: 0.01
    duration: 10.0
    profile:
      type: constant_twist
      v: 1.0
      omega: 0.5
    start:
      x: 0.5
      y: 0.0
      theta: 0.0
    gains:
      k_e: 0.5
      k_mu: 3.3
'''


def write(tmp_path: Path, text: str, name: str = 'scenario.yaml') -> Path:
    path = tmp_path / name
    path.write_text(text, encoding='utf-8')
    return path


# ---------------------------------------------------------------------------------------
# Scalars typed as rcl_yaml_param_parser types them (its get_value: bool words, strtol with
# base 0 in int64, the YAML .inf/.nan words, strtod without a range error, else a string).

NAN = object()  # stands for "a NaN", which compares unequal to itself

ROS_SCALARS: list[tuple[str, Any]] = [
    ('1.0e9', 1e9), ('1e9', 1e9), ('.5', 0.5), ('5.', 5.0), ('-.5', -0.5), ('1.5e+3', 1500.0),
    ('1E5', 1e5), ('0.0', 0.0), ('0x1.8p1', 3.0), ('0x10.8', 16.5),
    ('12', 12), ('+5', 5), ('-5', -5), ('-0', 0), ('00', 0), ('010', 8), ('0x1F', 31),
    ('-0x1F', -31), ('9223372036854775807', 2 ** 63 - 1),
    ('08', 8.0), ('0009', 9.0),  # not octal: strtol stops at 8, strtod reads it
    ('9223372036854775808', 9223372036854775808.0),  # strtol overflows: a double
    ('inf', math.inf), ('-Infinity', -math.inf), ('.inf', math.inf), ('-.Inf', -math.inf),
    ('+.INF', math.inf), ('nan', NAN), ('.NaN', NAN), ('nan(abc)', NAN),
    ('y', True), ('Yes', True), ('TRUE', True), ('on', True), ('n', False), ('Off', False),
    ('false', False),
    ('tRue', 'tRue'), ('null', 'null'), ('~', '~'), ('.Nan', '.Nan'), ('1_000', '1_000'),
    ('0o17', '0o17'), ('0x', '0x'), ('1e', '1e'), ('.e5', '.e5'),
    ('1e999', '1e999'), ('1e-310', '1e-310'), ('4.9e-324', '4.9e-324'),  # ERANGE
    ("'1.0'", '1.0'), ('"5"', '5'), ("'true'", 'true'),
]


def _same(value: Any, expected: Any) -> bool:
    if expected is NAN:
        return isinstance(value, float) and math.isnan(value)
    return type(value) is type(expected) and value == expected


@pytest.mark.parametrize(('text', 'expected'), ROS_SCALARS, ids=[t for t, _ in ROS_SCALARS])
def test_scalars_are_typed_as_rcl_types_them(text: str, expected: Any) -> None:
    tree = parse_parameter_yaml(f'key: {text}\n', 'test')
    assert _same(tree['key'], expected), (text, tree['key'])


def test_block_scalars_are_typed_quoted_ones_are_not() -> None:
    tree = parse_parameter_yaml("a: |-\n  5\nb: '5'\nc: [1.0, '2.0', 1e9]\n", 'test')
    assert _same(tree['a'], 5) and _same(tree['b'], '5')
    assert [type(x) for x in tree['c']] == [float, str, float]
    assert ros_scalar('5', "'") == '5' and ros_scalar('5', None) == 5


@pytest.mark.ros
def test_scalars_agree_with_rcl_itself(tmp_path: Path) -> None:
    """The same file through rcl (a node's --params-file) gives the same types and values."""
    pytest.importorskip('rclpy')
    from rclpy.node import Node

    from unicycle_tracking.ros.runner import private_context

    lines = ['/**:', '  ros__parameters:']
    lines += [f'    k{i}: {text}' for i, (text, _) in enumerate(ROS_SCALARS)]
    path = write(tmp_path, '\n'.join(lines) + '\n')
    ours = parse_parameter_yaml(path.read_text(encoding='utf-8'), str(path))
    ours = ours['/**']['ros__parameters']
    with private_context() as ctx:
        node = Node('probe', context=ctx, cli_args=['--ros-args', '--params-file', str(path)],
                    automatically_declare_parameters_from_overrides=True)
        try:
            for i, (text, _) in enumerate(ROS_SCALARS):
                theirs = node.get_parameter(f'k{i}').value
                mine = ours[f'k{i}']
                if isinstance(theirs, float) and math.isnan(theirs):
                    assert isinstance(mine, float) and math.isnan(mine), text
                else:
                    assert type(mine) is type(theirs) and mine == theirs, (text, mine, theirs)
        finally:
            node.destroy_node()
    assert len(ours) == len(ROS_SCALARS)


def test_scenario_floats_as_ros_reads_them(tmp_path: Path) -> None:
    text = SCENARIO.replace('duration: 10.0', 'duration: 1e2').replace('v: 1.0', 'v: .5')
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.duration == 100.0
    assert scenario.profile.sample(0.0).v == 0.5
    # 1.0e9 is a double (PyYAML 1.1 read it as a string): the range check speaks, not the type
    path = write(tmp_path, SCENARIO.replace('duration: 10.0', 'duration: 1.0e9'))
    with pytest.raises(ScenarioError, match=r'duration: 1000000000.0 is outside \[0.001, 1e'):
        load_scenario(path)
    # ints stay ints (ROS parameters are typed), and bools are ROS's words
    path = write(tmp_path, SCENARIO.replace('dt: 0.01', 'dt: 1'))
    with pytest.raises(ScenarioError, match='dt: expected a float, got int 1'):
        load_scenario(path)
    text = SCENARIO + ('    envelope:\n      from_profile: n\n      v_r_min: 0.7\n'
                       '      v_r_max: 1.2\n      omega_r_max: 0.5\n')
    scenario = load_scenario(write(tmp_path, text))
    assert scenario.envelope.v_r_min == 0.7  # the override was used: from_profile is false


# ---------------------------------------------------------------------------------------
# Duplicate keys.

DUPLICATES = {
    'same-mapping': (SCENARIO.replace('      k_mu: 3.3\n', '      k_mu: 3.3\n      k_e: 0.9\n'),
                     "duplicate key 'gains.k_e' at line 17 (first at line 15)"),
    'top-level': (SCENARIO.replace('    dt: 0.01\n', '    dt: 0.01\n    dt: 0.02\n'),
                  "duplicate key 'dt' at line 5 (first at line 4)"),
    'dotted-and-nested': (SCENARIO + '    gains.k_mu: 2.0\n',
                          "duplicate key 'gains.k_mu' at line 17 (first at line 16)"),
    'section-twice': (SCENARIO + '/**:\n  ros__parameters:\n    dt: 0.01\n',
                      "duplicate key '/**' at line 17 (first at line 1)"),
    'node-and-slash-node': ('tracking_controller:\n  ros__parameters:\n    dt: 0.01\n'
                            '/tracking_controller:\n  ros__parameters:\n    dt: 0.01\n',
                            "section '/tracking_controller' is given twice"),
}


@pytest.mark.parametrize('case', sorted(DUPLICATES))
def test_duplicate_keys_are_an_error_naming_key_and_line(case: str, tmp_path: Path) -> None:
    text, phrase = DUPLICATES[case]
    path = write(tmp_path, text)
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f'{path}: ') and '\n' not in message
    assert phrase in message


def test_a_key_without_a_value_names_its_line(tmp_path: Path) -> None:
    path = write(tmp_path, SCENARIO.replace('      v: 1.0', '      v:'))
    with pytest.raises(ScenarioError, match=r': line 8: profile.v has no value$'):
        load_scenario(path)


# ---------------------------------------------------------------------------------------
# The envelope: certified bounds, in memory that does not grow with the duration.

TWO_SINES = TermsProfile(
    TimeSeries(1.0, (Sinusoid(0.3, 1.0), Sinusoid(0.2, 2.0, 0.5))),
    TimeSeries(0.1, (Sinusoid(0.4, 0.7), Sinusoid(0.3, 1.3, 1.0)), (Rational(0.0, 0.5, 2.0),)))
# v_r = 1.1 + 0.3 sin 3t + 0.5 / (t + 1): its maximum is early, its minimum tends to 0.8
SINE_AND_RATIONAL = TermsProfile(
    TimeSeries(1.0, (Sinusoid(0.3, 3.0),), (Rational(0.1, 0.5, 1.0),)),
    TimeSeries(0.0, (Sinusoid(0.5, 0.25),)))


def dense_range(profile: Any, duration: float, count: int = 2_000_001) -> tuple[float, ...]:
    t = np.linspace(0.0, duration, count)
    v, omega = profile.twist(t)
    return float(v.min()), float(v.max()), float(np.abs(omega).max())


def eight_file(tmp_path: Path) -> TrajectoryFile:
    eight = FigureEight(2.0, 1.0, 30.0)
    lines = ['t,x,y,theta']
    for t in np.linspace(0.0, 30.0, 301):
        ref = eight.sample(float(t))
        lines.append(f'{ref.t!r},{ref.x!r},{ref.y!r},{ref.theta!r}')
    path = tmp_path / 'eight.csv'
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return TrajectoryFile.from_csv(str(path))


@pytest.mark.parametrize('name', ['two-sines', 'sine-and-rational', 'figure-eight', 'file'])
def test_envelope_bounds_a_dense_sample(name: str, tmp_path: Path) -> None:
    profile = {'two-sines': TWO_SINES, 'sine-and-rational': SINE_AND_RATIONAL,
               'figure-eight': FigureEight(2.0, 1.0, 30.0)}.get(name) or eight_file(tmp_path)
    duration = 20.0
    envelope = profile.envelope(duration)
    v_min, v_max, omega_max = dense_range(profile, duration)
    # a bound: never inside the sampled range; tight: within 1e-6 of it (10 us spacing)
    assert v_min - 1e-6 <= envelope.v_r_min <= v_min
    assert v_max <= envelope.v_r_max <= v_max + 1e-6
    assert omega_max <= envelope.omega_r_max <= omega_max + 1e-6


def test_envelope_over_a_million_seconds_is_still_tight() -> None:
    # v_r of TWO_SINES is 2 pi periodic (frequencies 1 and 2, no rational term): its range
    # over 1e6 s is that of one period.
    long = TWO_SINES.envelope(1e6)
    v_min, v_max, _ = dense_range(TWO_SINES, 2.0 * math.pi)
    assert v_min - 1e-6 <= long.v_r_min <= v_min
    assert v_max <= long.v_r_max <= v_max + 1e-6
    # The maximum is in the first seconds, where 0.5 / (t + 1) is large; later the terms
    # together cannot reach it (1.1 + 0.3 + 0.5 / 21 < 1.7 after 20 s).
    long = SINE_AND_RATIONAL.envelope(1e6)
    assert long.v_r_max == pytest.approx(dense_range(SINE_AND_RATIONAL, 20.0)[1], abs=1e-6)
    assert long.v_r_max >= dense_range(SINE_AND_RATIONAL, 20.0)[1]
    # The minimum: sin 3t reaches -1 within 2 pi / 3 of the end, where 0.5 / (t + 1) exceeds
    # its final value by at most 0.5 (2 pi / 3) / 1e12: min v_r is 0.8 + 0.5 / (1e6 + 1) to that.
    expected = 0.8 + 0.5 / (1e6 + 1.0)
    assert expected - 1e-9 <= long.v_r_min <= expected + 0.5 * (2 * math.pi / 3) / 1e12
    assert long.omega_r_max == pytest.approx(0.5, abs=1e-12) and long.omega_r_max >= 0.5


def test_envelope_speed_crossing_zero_names_the_time() -> None:
    # v_r = 0.2 + 0.6 sin t + 0.6 sin 2t: positive at 0, negative around its minimum in
    # each 2 pi period; the error names that minimum, found by the search (two terms).
    profile = TermsProfile(TimeSeries(0.2, (Sinusoid(0.6, 1.0), Sinusoid(0.6, 2.0))),
                           TimeSeries(0.1))
    t = np.linspace(0.0, 2 * math.pi, 2_000_001)
    v, _ = profile.twist(t)
    with pytest.raises(ProfileError, match=r'v_r must be > 0') as info:
        profile.envelope(1e6)
    found = re.search(r'v_r\(([0-9.]+) s\) = (-?[0-9.]+) m/s', str(info.value))
    assert found is not None, str(info.value)
    assert float(found.group(1)) == pytest.approx(float(t[np.argmin(v)]), abs=2e-3)
    assert float(found.group(2)) == pytest.approx(float(v.min()), abs=1e-6)


RSS_PROBE = textwrap.dedent('''\
    import json, resource, sys
    from unicycle_tracking.core.params.scenario import load_scenario
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    scenario = load_scenario(sys.argv[1], duration=float(sys.argv[2]))
    after = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({'kb': after - before, 'v_r_min': scenario.envelope.v_r_min}))
''')

TERMS_SCENARIO = SCENARIO.replace('''      type: constant_twist
      v: 1.0
      omega: 0.5
''', '''      type: terms
      v_r:
        constant: 1.0
        sin_amplitude: [0.3, 0.2]
        sin_frequency: [1.0, 2.7]
        rational_b: [0.5]
        rational_c: [2.0]
      omega_r:
        sin_amplitude: [0.4, 0.3]
        sin_frequency: [0.7, 1.3]
''')


def peak_rss_growth(scenario: str, duration: float) -> dict[str, float]:
    """Load a scenario in a fresh interpreter; return the peak-RSS growth (kB) of the load."""
    done = subprocess.run([sys.executable, '-c', RSS_PROBE, scenario, repr(duration)],
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    return dict(json.loads(done.stdout))


@pytest.mark.parametrize('scenario', ['curvilinear', 'spiral_comparative', 'terms'])
def test_envelope_memory_does_not_grow_with_duration(scenario: str, tmp_path: Path) -> None:
    # The old 200-per-second grid needed ~5 arrays of 2e8 doubles (8 GB) at 1e6 s.
    name = str(write(tmp_path, TERMS_SCENARIO)) if scenario == 'terms' else scenario
    short = peak_rss_growth(name, 20.0)
    long = peak_rss_growth(name, 1e6)
    assert long['kb'] < 40 * 1024, long
    assert long['kb'] < short['kb'] + 30 * 1024, (short, long)
    assert 0.0 < long['v_r_min'] <= short['v_r_min'] + 1e-12


# ---------------------------------------------------------------------------------------
# Non-finite values: inf only where it means "no limit" (limits.*); never NaN.

TERMS_KEYS = SCENARIO.replace('''      type: constant_twist
      v: 1.0
      omega: 0.5
''', '''      type: terms
      v_r:
        constant: 1.0
        sin_amplitude: [0.1]
        sin_frequency: [1.0]
''')
NON_FINITE_KEYS = {
    'start.x': ('      x: 0.5', '      x: {}'),
    'start.theta': ('      theta: 0.0', '      theta: {}'),
    'profile.v': ('      v: 1.0', '      v: {}'),
    'profile.omega': ('      omega: 0.5', '      omega: {}'),
    'dt': ('    dt: 0.01', '    dt: {}'),
    'duration': ('    duration: 10.0', '    duration: {}'),
    'gains.k_e': ('      k_e: 0.5', '      k_e: {}'),
    'gains.k_mu': ('      k_mu: 3.3', '      k_mu: {}'),
    'envelope.v_r_max': ('    gains:', '    envelope:\n      from_profile: false\n'
                                        '      v_r_max: {}\n    gains:'),
    'profile.v_r.constant': ('        constant: 1.0', '        constant: {}'),
    'profile.x0': ('      type: terms', '      type: terms\n      x0: {}'),
}


@pytest.mark.parametrize('value', ['.inf', '-.inf', '.nan', 'inf', 'nan'])
@pytest.mark.parametrize('key', sorted(NON_FINITE_KEYS))
def test_non_finite_value_is_a_one_line_error_naming_the_key(key: str, value: str,
                                                               tmp_path: Path) -> None:
    old, new = NON_FINITE_KEYS[key]
    base = TERMS_KEYS if key.startswith('profile.') and key not in (
        'profile.v', 'profile.omega') else SCENARIO
    assert old in base
    path = write(tmp_path, base.replace(old, new.format(value)))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f'{path}: ') and '\n' not in message
    assert f'{key}: ' in message
    assert f'must be finite, got {"nan" if "nan" in value else ""}' in message


@pytest.mark.parametrize('key', ['limits.v_max', 'limits.omega_max', 'limits.accel_max',
                                 'limits.alpha_max'])
def test_inf_means_no_limit_for_limits(key: str, tmp_path: Path) -> None:
    name = key.split('.')[1]
    text = SCENARIO + f'    limits:\n      {name}: .inf\n'
    assert load_scenario(write(tmp_path, text)).params[key] == math.inf
    for bad, phrase in (('.nan', 'must be finite, got nan'),
                        ('-.inf', r'-inf is outside \[0, inf\]')):
        path = write(tmp_path, SCENARIO + f'    limits:\n      {name}: {bad}\n', 'bad.yaml')
        with pytest.raises(ScenarioError, match=re.escape(key) + ': ' + phrase):
            load_scenario(path)


@pytest.mark.parametrize('flag', ['--duration=inf', '--dt=nan', '--duration=-inf'])
def test_cli_non_finite_override_exits_2(flag: str, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    from unicycle_tracking.cli import main

    out = tmp_path / 'x.csv'
    code = main(['simulate', 'curvilinear', flag, '--out', str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith('error: ') and err.count('\n') == 1, err
    assert flag[2:].split('=')[0] + ': ' in err
    assert not out.exists()


@pytest.mark.parametrize('command', ['simulate', 'bounds'])
def test_cli_non_finite_file_value_exits_2(command: str, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from unicycle_tracking.cli import main

    path = write(tmp_path, SCENARIO.replace('      x: 0.5', '      x: .inf'))
    out = tmp_path / 'x.csv'
    args = [command, str(path)] + (['--out', str(out)] if command == 'simulate' else [])
    code = main(args)
    err = capsys.readouterr().err
    assert code == 2 and err.count('\n') == 1, err
    assert err.startswith(f'error: {path}: ') and 'start.x: must be finite, got inf' in err
    assert not out.exists()


def test_run_with_an_infinite_start_exits_2_before_starting_anything(tmp_path: Path) -> None:
    # Run, it would hang silently (step 0 re-sent forever): it is refused at load, in a real
    # process.
    done = subprocess.run(
        [sys.executable, '-m', 'unicycle_tracking.cli', 'run', 'curvilinear', '--start', 'inf',
         '0', '0', '--bag-dir', str(tmp_path)],
        capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 2, done.stderr
    assert done.stderr.startswith('error: ') and done.stderr.count('\n') == 1, done.stderr
    assert 'start.x: must be finite, got inf' in done.stderr
    assert list(tmp_path.iterdir()) == []


@pytest.mark.ros
def test_node_refuses_a_non_finite_parameter() -> None:
    pytest.importorskip('rclpy')
    from unicycle_tracking.core.params.scenario import resolve_scenario_path
    from unicycle_tracking.nodes.kinematic_plant import KinematicPlant
    from unicycle_tracking.nodes.tracking_controller import TrackingController
    from unicycle_tracking.ros.runner import private_context

    args = ['--ros-args', '--params-file', str(resolve_scenario_path('curvilinear'))]
    with private_context() as ctx:
        with pytest.raises(ScenarioError, match=r'^node kinematic_plant: start.x: must be finite'):
            KinematicPlant(context=ctx, cli_args=args + ['-p', 'start.x:=inf'])
        with pytest.raises(ScenarioError, match=r'gains.k_e: must be finite, got nan$'):
            TrackingController(context=ctx, cli_args=args + ['-p', 'gains.k_e:=nan'])
        node = TrackingController(context=ctx, cli_args=args + ['-p', 'limits.v_max:=.inf'])
        try:
            assert node.core.limits.v_max == math.inf
        finally:
            node.destroy_node()


# ---------------------------------------------------------------------------------------
# Files that are not UTF-8 text.

@pytest.mark.parametrize('data', [
    b'\xff\xfe/\x00*\x00*\x00:\x00',  # UTF-16
    SCENARIO.replace('scenario: faults', '# caf\xe9\n    scenario: faults').encode('latin-1'),
    b'\x89PNG\r\n\x1a\n\x00\x00',
])
def test_non_utf8_file_is_a_one_line_error(data: bytes, tmp_path: Path,
                                           capsys: pytest.CaptureFixture[str]) -> None:
    from unicycle_tracking.cli import main

    path = tmp_path / 'scenario.yaml'
    path.write_bytes(data)
    with pytest.raises(ScenarioError, match=r'not a UTF-8 text file \(byte 0x[0-9a-f]{2} at '
                                            r'offset \d+\)'):
        load_scenario(path)
    for command in (['bounds', str(path)], ['simulate', str(path), '--out',
                                              str(tmp_path / 'x.csv')]):
        code = main(command)
        err = capsys.readouterr().err
        assert code == 2 and err.startswith(f'error: {path}: not a UTF-8 text file'), err
        assert err.count('\n') == 1


def test_control_characters_are_a_one_line_yaml_error(tmp_path: Path) -> None:
    path = write(tmp_path, SCENARIO.replace('scenario: faults', 'scenario: fa\x00ults'))
    with pytest.raises(ScenarioError) as info:
        load_scenario(path)
    message = str(info.value)
    assert message.startswith(f'{path}: not valid YAML') and '\n' not in message
