"""`unicycle-tracking inspect` on bags written from the pure simulator, and on bad bags.

The bags are written with BagWriter from simulate_sampled's arrays, with the stack's topic
names and types, so the expected numbers are the simulator's own: inspect recomputes
e, mu, alpha and D from the recorded poses and must land on them.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
import re
import shutil
from typing import Any

import numpy as np
import pytest

from helpers.messages import (
    T, TS, header as _header, odometry as _odometry, time_msg as _time, vector3 as _vec)

from unicycle_tracking.analysis import inspection as inspection_package
from unicycle_tracking.analysis.inspection import InspectError, LoopHealth, inspect_bag
from unicycle_tracking.analysis.reader import TopicNames, TopicStats
from unicycle_tracking.bag import BagWriter
from unicycle_tracking.cli import main
from unicycle_tracking.core.params.scenario import load_scenario, resolve_scenario_path
from unicycle_tracking.core.sim.pure import SimResult, simulate_sampled, step_time_ns
from unicycle_tracking.core.study.metrics import settling_time

SCENARIO = 'curvilinear'
DURATION = 12.0  # long enough to settle below 1 cm (10.58 s) and in e_theta (4.71 s)
LATENCY_NS = 2_000_000  # cmd_vel is received 2 ms after the odometry it answers
HEADER = 't,x,y,theta,x_r,y_r,theta_r,v,omega,v_r,omega_r,e_x,e_y,e_theta,mu,alpha,D'
STACK_TYPES = {
    '/odom': 'nav_msgs/msg/Odometry',
    '/reference': 'nav_msgs/msg/Odometry',
    '/reference/accel': 'geometry_msgs/msg/AccelStamped',
    '/cmd_vel': 'geometry_msgs/msg/TwistStamped',
    '/clock': 'rosgraph_msgs/msg/Clock',
    '/tracking/state': 'std_msgs/msg/Float64MultiArray',
}


def write_sim_bag(path: Path, result: SimResult, scenario_name: str = SCENARIO, *,
                  topics: dict[str, str] | None = None, t0_ns: int = 0,
                  cmd_twist: bool = False, odom_nan_at: int | None = None) -> Path:
    """Write a bag of the run `result`; topics maps a role to its name (stack names)."""
    sc = load_scenario(scenario_name)
    names = {'odom': '/odom', 'reference': '/reference', 'reference_accel': '/reference/accel',
             'cmd_vel': '/cmd_vel', 'clock': '/clock', 'state': '/tracking/state'}
    if topics is not None:
        names = topics
    types = {'odom': 'nav_msgs/msg/Odometry', 'reference': 'nav_msgs/msg/Odometry',
             'reference_accel': 'geometry_msgs/msg/AccelStamped',
             'cmd_vel': 'geometry_msgs/msg/Twist' if cmd_twist
             else 'geometry_msgs/msg/TwistStamped',
             'clock': 'rosgraph_msgs/msg/Clock', 'state': 'std_msgs/msg/Float64MultiArray'}
    dt = float(result.t[1] - result.t[0])
    with BagWriter(path) as bag:
        for role, name in names.items():
            bag.add_topic(name, types[role])

        def put(role: str, log_ns: int, msg: Any) -> None:
            if role in names:
                bag.write(names[role], log_ns, bytes(TS.serialize_cdr(msg, types[role])))

        for k in range(len(result.t)):
            ns = t0_ns + step_time_ns(k, dt)
            ref = sc.profile.sample(result.t[k])
            put('clock', ns, T['rosgraph_msgs/msg/Clock'](clock=_time(ns)))
            put('reference', ns, _odometry(ns, result.x_r[k], result.y_r[k], result.theta_r[k],
                                           result.v_r[k], result.omega_r[k]))
            put('reference_accel', ns, T['geometry_msgs/msg/AccelStamped'](
                header=_header(ns), accel=T['geometry_msgs/msg/Accel'](
                    linear=_vec(ref.dv), angular=_vec(z=ref.domega))))
            x = math.nan if k == odom_nan_at else result.x[k]
            put('odom', ns, _odometry(ns, x, result.y[k], result.theta[k], result.v[k],
                                      result.omega[k]))
            twist = T['geometry_msgs/msg/Twist'](linear=_vec(result.v[k]),
                                                 angular=_vec(z=result.omega[k]))
            cmd = twist if cmd_twist else T['geometry_msgs/msg/TwistStamped'](
                header=_header(ns, 'base_link'), twist=twist)
            put('cmd_vel', ns + LATENCY_NS, cmd)
            state = T['std_msgs/msg/Float64MultiArray'](
                layout=T['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0),
                data=np.zeros(17))
            put('state', ns + LATENCY_NS, state)
    return path


def write_run_info(bag: Path, scenario_name: str = SCENARIO, **extra: Any) -> Path:
    """Write the run.json `unicycle-tracking run` keeps beside a bag."""
    sc = load_scenario(scenario_name, duration=DURATION)
    info = {'scenario': sc.name, 'scenario_file': str(resolve_scenario_path(scenario_name)),
            'overrides': {'duration': DURATION}, 'realtime': False,
            'gains': {'k_e': sc.gains.k_e, 'k_mu': sc.gains.k_mu},
            'envelope': {'v_r_min': sc.envelope.v_r_min, 'v_r_max': sc.envelope.v_r_max,
                         'omega_r_max': sc.envelope.omega_r_max},
            'dt': sc.dt, 'duration': sc.duration, **extra}
    folder = bag.parent / f'{bag.name}.logs'
    folder.mkdir()
    (folder / 'run.json').write_text(json.dumps(info))
    return folder / 'run.json'


@pytest.fixture(scope='module')
def full_bag(tmp_path_factory: pytest.TempPathFactory, sim: SimResult) -> Path:
    bag = write_sim_bag(tmp_path_factory.mktemp('full') / 'run', sim)
    write_run_info(bag)
    return bag


def run_cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str, str]:
    status = main(args)
    captured = capsys.readouterr()
    return status, captured.out, captured.err


# ---------------------------------------------------------------------------------------
# The numbers.

def test_inspect_reproduces_the_simulators_metrics(full_bag: Path, sim: SimResult) -> None:
    data = inspect_bag(full_bag).as_dict()
    tr = data['tracking']
    dt = 0.01
    e = np.hypot(sim.e_x, sim.e_y)
    # The simulator's own settling times, from its own arrays.
    for key, signal, threshold in (('settle_5cm', e, 0.05), ('settle_1cm', e, 0.01),
                                   ('settle_etheta', sim.e_theta, 0.01)):
        expected = settling_time(sim.t, signal, threshold)
        assert expected is not None and tr[key] is not None
        assert abs(tr[key] - expected) <= dt + 1e-12, key
    assert 7.0 < tr['settle_5cm'] < 8.0  # the paper's "about 8 s"
    assert tr['max_e'] == pytest.approx(float(e.max()), abs=1e-9)
    assert tr['max_e'] == pytest.approx(math.hypot(1.2, 1.2), abs=1e-9)  # the start
    assert tr['max_mu'] == pytest.approx(float(np.abs(sim.mu).max()), abs=1e-9)
    assert tr['min_D'] == pytest.approx(float(sim.D.min()), abs=1e-9)
    assert tr['peak_v'] == pytest.approx(float(np.abs(sim.v).max()), abs=1e-12)
    assert tr['peak_omega'] == pytest.approx(float(np.abs(sim.omega).max()), abs=1e-12)
    assert tr['samples'] == len(sim.t) == round(DURATION / dt) + 1
    # Integrals by the trapezoid rule over the simulator's arrays.
    assert tr['iae'] == pytest.approx(np.sum((e[1:] + e[:-1]) * np.diff(sim.t)) / 2, rel=1e-9)
    assert tr['ise'] == pytest.approx(
        np.sum((e[1:] ** 2 + e[:-1] ** 2) * np.diff(sim.t)) / 2, rel=1e-9)
    effort = sim.v ** 2 + sim.omega ** 2
    assert tr['effort'] == pytest.approx(
        np.sum((effort[1:] + effort[:-1]) * np.diff(sim.t)) / 2, rel=1e-9)


def test_bounds_and_start_checks(full_bag: Path) -> None:
    data = inspect_bag(full_bag).as_dict()
    b = data['bounds']
    sc = load_scenario(SCENARIO, duration=DURATION)
    assert b['s'] == pytest.approx(
        sc.envelope.v_r_min / math.hypot(0.5, sc.envelope.omega_r_max), abs=1e-12)
    assert b['s'] == pytest.approx(1.5 / math.hypot(0.5, 0.5), abs=1e-6)  # the paper's 2.12
    assert b['within_s'] is True and b['d_positive'] is True and b['first_violation'] is None
    start = b['start']
    assert start['e0_norm'] == pytest.approx(math.hypot(1.2, 1.2), abs=1e-9)
    assert start['e_theta0'] == pytest.approx(0.3, abs=1e-9)
    assert start['mu0'] == pytest.approx(0.420, abs=1e-3)  # the paper's mu0 of Sec. 4.1
    # mu0 = 0.42 is inside the printed (q1 = v_r_max) bound 0.50 but outside the proof's.
    printed, proof = start['readings']['printed'], start['readings']['proof']
    assert start['q1_factor'] == 1.0 and printed['q1_factor'] == 1.0
    assert proof['q1_factor'] == 2.0
    assert printed['mu0_bound'] == pytest.approx(0.503, abs=1e-3)
    assert proof['mu0_bound'] == pytest.approx(0.277, abs=1e-3)
    assert printed['mu0_ok'] is True and proof['mu0_ok'] is False
    assert start['ok'] is printed['ok'] is True


def test_first_violation_when_s_is_exceeded(tmp_path: Path) -> None:
    """The spiral of 4.3 starts outside (51): the violation is at t = 0 with ||e(0)||."""
    sc = load_scenario('spiral_comparative', duration=3.0)
    res = simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt, duration=sc.duration)
    bag = write_sim_bag(tmp_path / 'spiral', res, 'spiral_comparative')
    data = inspect_bag(bag, scenario='spiral_comparative').as_dict()
    v = data['bounds']['first_violation']
    assert data['bounds']['within_s'] is False
    assert v['condition'] == '||e|| < s' and v['t'] == 0.0
    assert v['value'] == pytest.approx(math.hypot(0.4, 0.3), abs=1e-9)


def test_a_bag_with_only_reference_odom_and_cmd_vel_gives_the_same_metrics(
        tmp_path: Path, full_bag: Path, sim: SimResult) -> None:
    """A real robot's bag: other topic names, Twist commands, gains from the command line."""
    topics = {'odom': '/robot/odom', 'reference': '/robot/reference',
              'cmd_vel': '/robot/cmd_vel'}
    bag = write_sim_bag(tmp_path / 'robot', sim, topics=topics, cmd_twist=True,
                        t0_ns=1_700_000_000_000_000_000)
    status = main(['inspect', str(bag), '--json', '--k-e', '0.5', '--k-mu', '3.3',
                   '--odom-topic', '/robot/odom', '--reference-topic', '/robot/reference',
                   '--cmd-vel-topic', 'robot/cmd_vel',
                   '--reference-accel-topic', '/robot/reference/accel'])
    assert status == 0
    robot = inspect_bag(bag, k_e=0.5, k_mu=3.3, names=TopicNames(
        '/robot/odom', '/robot/reference', '/robot/reference/accel', '/robot/cmd_vel'))
    full = inspect_bag(full_bag)
    a, b = robot.as_dict(), full.as_dict()
    for key, value in b['tracking'].items():
        assert a['tracking'][key] == pytest.approx(value, rel=1e-12, abs=1e-12), key
    assert a['gains_source'] == 'command line' and a['scenario'] is None
    assert a['envelope_source'] == 'recorded reference'
    # The envelope of the recorded reference is the profile's over the run.
    sc = load_scenario(SCENARIO, duration=DURATION)
    assert a['envelope']['v_r_min'] == pytest.approx(sc.envelope.v_r_min, abs=1e-3)
    assert a['envelope']['omega_r_max'] == pytest.approx(sc.envelope.omega_r_max, abs=1e-3)
    assert a['mode'] is None and a['health']['lockstep'] is None  # no /clock, no run.json
    assert any('/robot/reference/accel' in w for w in a['warnings'])
    assert a['health']['latency_s']['p50'] == pytest.approx(LATENCY_NS * 1e-9, abs=1e-12)


def test_loop_health(full_bag: Path, sim: SimResult) -> None:
    h = inspect_bag(full_bag).as_dict()['health']
    n = len(sim.t)
    assert h['topics']['/odom']['count'] == n
    assert h['topics']['/odom']['rate_hz'] == pytest.approx(100.0, rel=1e-9)
    assert h['topics']['/odom']['max_gap_s'] == pytest.approx(0.01, abs=1e-9)
    assert h['topics']['/odom']['gaps'] == 0
    assert h['topics']['/cmd_vel']['type'] == 'geometry_msgs/msg/TwistStamped'
    assert h['lockstep'] == {'expected_samples': n, 'distinct_odom_stamps': n,
                             'missed_steps': 0, 'duplicate_odom': 0}
    lat = h['latency_s']
    assert lat['count'] == n
    for key in ('p50', 'p99', 'max'):
        assert lat[key] == pytest.approx(LATENCY_NS * 1e-9, abs=1e-12)
    assert h['latency_clock'] == 'sim'
    assert h['controller']['dropped'] == 0 and h['controller']['source'] == '/tracking/state'
    assert h['missing_reference'] == 0 and h['cmd_vel_unmatched'] == 0


def test_inspect_reads_the_bag_once(full_bag: Path, sim: SimResult,
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    from rosbags.highlevel import AnyReader

    passes: list[object] = []
    original = AnyReader.messages

    def counted(self: AnyReader, *args: Any, **kwargs: Any) -> Any:
        passes.append(kwargs.get('connections'))
        return original(self, *args, **kwargs)

    monkeypatch.setattr(AnyReader, 'messages', counted)
    inspection = inspect_bag(full_bag)
    assert passes == [None]  # one pass over every connection
    health = inspection.health
    assert isinstance(health, LoopHealth)
    assert health.topics['/odom'] == TopicStats('nav_msgs/msg/Odometry', len(sim.t),
                                                pytest.approx(100.0, rel=1e-9),
                                                pytest.approx(0.01, abs=1e-9), 0)
    assert health.as_dict() == inspection.as_dict()['health']


def test_topic_stats_by_hand() -> None:
    ms = 1_000_000
    stats = TopicStats.from_receipts('std_msgs/msg/Empty', [0, 10 * ms, 20 * ms, 50 * ms,
                                                            60 * ms])
    # Intervals 10, 10, 30, 10 ms: median 10 ms, one longer than twice that.
    assert stats.count == 5 and stats.gaps == 1
    assert stats.rate_hz == pytest.approx(4 / 0.06)
    assert stats.max_gap_s == pytest.approx(0.03)
    # Each message twice (received together): the zero intervals do not make the median.
    doubled = TopicStats.from_receipts(None, [t for t in (0, 10, 20, 50, 60)
                                              for t in (t * ms, t * ms)])
    assert doubled.count == 10 and doubled.gaps == 1
    assert TopicStats.from_receipts(None, [5]) == TopicStats(None, 1, None, None, 0)
    two = TopicStats.from_receipts(None, [0, 40 * ms])
    assert (two.rate_hz, two.max_gap_s, two.gaps) == (pytest.approx(25.0), pytest.approx(0.04),
                                                      0)


def test_missed_steps_gaps_and_non_finite_poses(tmp_path: Path, sim: SimResult) -> None:
    """Drop ten odometry messages and make one pose NaN: inspect counts both."""
    bag = tmp_path / 'holes'
    write_sim_bag(bag, sim, odom_nan_at=50)
    # Rewrite without odometry for steps 100..109: a hole in a lockstep run.
    holes = tmp_path / 'holes2'
    from rosbags.highlevel import AnyReader

    with AnyReader([bag], default_typestore=TS) as reader, BagWriter(holes) as out:
        for conn in reader.connections:
            out.add_topic(conn.topic, conn.msgtype)
        odom_k = 0
        for conn, log_ns, raw in reader.messages():
            if conn.topic == '/odom':
                odom_k += 1
                if 101 <= odom_k <= 110:
                    continue
            out.write(conn.topic, log_ns, raw)
    write_run_info(holes)
    data = inspect_bag(holes).as_dict()
    h = data['health']
    n = len(sim.t)
    assert h['odom_non_finite'] == 1
    assert h['lockstep']['expected_samples'] == n
    assert h['lockstep']['distinct_odom_stamps'] == n - 11
    assert h['lockstep']['missed_steps'] == 11
    assert h['topics']['/odom']['gaps'] == 1
    assert h['topics']['/odom']['max_gap_s'] == pytest.approx(0.11, abs=1e-9)
    assert data['tracking']['samples'] == n - 11
    assert any('11 of' in w for w in data['warnings'])


# ---------------------------------------------------------------------------------------
# Output formats.

def test_json_schema(full_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, out, err = run_cli(['inspect', str(full_bag), '--json'], capsys)
    assert status == 0 and err == ''
    data = json.loads(out)
    assert data['schema_version'] == inspection_package.SCHEMA_VERSION == 1
    top = {'schema_version', 'bag', 'inspected', 'scenario', 'scenario_file', 'gains',
           'gains_source', 'envelope', 'envelope_source', 'mode', 'dt', 'duration',
           'topics_used', 'topics_source', 'tracking', 'bounds', 'health', 'end', 'goals',
           'warnings'}
    assert set(data) == top
    doc = (Path(__file__).resolve().parents[1] / 'docs' / 'inspect_json.md').read_text(
        encoding='utf-8')
    for key in top | set(data['tracking']) | set(data['bounds']) | set(data['health']) \
            | set(data['end']):
        assert re.search(rf'\b{re.escape(key)}\b', doc), f'{key} is not documented'
    assert set(data['tracking']) == {
        'samples', 'duration', 'settle_5cm', 'settle_1cm', 'settle_etheta', 'max_e', 'iae',
        'ise', 'max_mu', 'min_D', 'peak_v', 'peak_omega', 'effort'}
    assert set(data['bounds']) == {'s', 'within_s', 'd_positive', 'first_violation', 'start'}
    assert set(data['bounds']['start']) == {'e0_norm', 'mu0', 'e_theta0', 'q1_factor', 'ok',
                                            'readings'}
    assert set(data['bounds']['start']['readings']) == {'printed', 'proof'}
    assert set(data['health']) == {
        'topics', 'gap_factor', 'lockstep', 'odom_non_finite', 'missing_reference',
        'odom_before_reference', 'odom_after_reference', 'cmd_vel_unmatched', 'latency_s',
        'latency_clock', 'controller', 'node_warnings'}
    assert set(data['health']['controller']) == {'dropped', 'non_finite', 'dropped_by_reason',
                                                 'source'}
    assert data['scenario'] == SCENARIO and data['mode'] == 'lockstep'
    assert data['gains'] == {'k_e': 0.5, 'k_mu': 3.3}
    assert data['gains_source'].startswith('run.json ')
    assert data['dt'] == 0.01 and data['duration'] == DURATION


def test_table(full_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = run_cli(['inspect', str(full_bag)], capsys)
    assert status == 0
    assert 'curvilinear: k_e = 0.5, k_mu = 3.3' in out
    assert re.search(r'\|\|e\|\| < 5 cm from 7\.\d\d s', out)
    assert '(51) ||e|| < s = 2.121 m: held; D > 0: held' in out
    assert 'lockstep: 1201 of 1201 steps recorded, 0 missed' in out
    assert 'control latency (sim clock' in out


def test_csv_has_the_simulators_columns_and_values(full_bag: Path, sim: SimResult,
                                                   tmp_path: Path,
                                                   capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / 'run.csv'
    status, _, _ = run_cli(['inspect', str(full_bag), '--csv', str(out)], capsys)
    assert status == 0
    expected = sim.write_csv(tmp_path / 'sim.csv')

    def read(path: Path) -> tuple[str, np.ndarray]:
        with path.open(newline='') as stream:
            header = stream.readline().rstrip('\r\n')
            rows = [[float(v) for v in row] for row in csv.reader(stream)]
        return header, np.array(rows)

    header, got = read(out)
    sim_header, want = read(expected)
    assert header == sim_header == HEADER
    assert got.shape == want.shape == (len(sim.t), 17)
    assert np.max(np.abs(got - want)) < 1e-9


def test_plots_option_writes_the_figures(full_bag: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    status, out, _ = run_cli(['inspect', str(full_bag), '--plots', str(tmp_path / 'figs')],
                             capsys)
    assert status == 0
    for name in ('xy', 'errors', 'velocities', 'e_theta', 'bounds'):
        path = tmp_path / 'figs' / f'{name}.png'
        assert path.read_bytes()[:8] == b'\x89PNG\r\n\x1a\n'
        assert f'wrote {path}' in out


# ---------------------------------------------------------------------------------------
# Bad input: one line, exit 2, no traceback.

def expect_error(args: list[str], capsys: pytest.CaptureFixture[str], *needles: str) -> str:
    status, out, err = run_cli(['inspect', *args], capsys)
    assert status == 2, (out, err)
    assert out == ''
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: '), err
    assert 'Traceback' not in err
    for needle in needles:
        assert needle in lines[0], (needle, lines[0])
    return lines[0]


def test_missing_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    expect_error([str(tmp_path / 'nope'), '--scenario', SCENARIO], capsys, 'no such bag')


def test_empty_folder(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    (tmp_path / 'empty').mkdir()
    expect_error([str(tmp_path / 'empty'), '--scenario', SCENARIO], capsys,
                 'the folder is empty, not a bag')


def test_text_file_as_mcap(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    text = tmp_path / 'notes.mcap'
    text.write_text('these are my notes, not a bag\n')
    expect_error([str(text), '--scenario', SCENARIO], capsys, 'not an MCAP file')
    folder = tmp_path / 'bag'
    folder.mkdir()
    shutil.copy(text, folder / 'bag_0.mcap')
    expect_error([str(folder), '--scenario', SCENARIO], capsys, 'not an MCAP file')
    empty = tmp_path / 'zero'
    empty.mkdir()
    (empty / 'zero_0.mcap').write_bytes(b'')
    expect_error([str(empty), '--scenario', SCENARIO], capsys, 'the file is empty')


def truncated_copy(full_bag: Path, target: Path, keep: float = 0.5) -> Path:
    """Copy a bag, drop its metadata.yaml and cut its MCAP file: what a killed recorder left."""
    shutil.copytree(full_bag, target)
    (target / 'metadata.yaml').unlink()
    mcap = next(target.glob('*.mcap'))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:int(len(data) * keep)])
    return target


def test_truncated_bag_says_to_repair_and_salvage_gives_partial_results(
        tmp_path: Path, full_bag: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = truncated_copy(full_bag, tmp_path / 'killed')
    before = {p.name: p.read_bytes() for p in bag.iterdir()}
    expect_error([str(bag), '--scenario', SCENARIO], capsys, 'unfinished bag',
                 f'unicycle-tracking bag repair {bag}')
    # The .mcap file itself, given directly: the same advice.
    expect_error([str(next(bag.glob('*.mcap'))), '--scenario', SCENARIO], capsys,
                 'unicycle-tracking bag repair')
    status, out, err = run_cli(['inspect', str(bag), '--scenario', SCENARIO, '--salvage',
                                '--json'], capsys)
    assert status == 0, err
    data = json.loads(out)
    assert 0 < data['tracking']['samples'] < round(DURATION / 0.01) + 1
    assert any('repaired temporary copy' in w and 'bag repair' in w for w in data['warnings'])
    assert data['inspected'] != data['bag']
    after = {p.name: p.read_bytes() for p in bag.iterdir()}
    assert after == before  # the bag itself is untouched


def test_bag_without_odom(tmp_path: Path, sim: SimResult,
                          capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_sim_bag(tmp_path / 'noodom', sim, topics={'reference': '/reference',
                                                           'cmd_vel': '/cmd_vel'})
    expect_error([str(bag), '--scenario', SCENARIO], capsys, 'has no /odom topic',
                 'it has: /cmd_vel, /reference')


def test_no_gains(tmp_path: Path, sim: SimResult, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_sim_bag(tmp_path / 'plain', sim, topics={'odom': '/odom',
                                                         'reference': '/reference'})
    expect_error([str(bag)], capsys, 'no gains', 'run.json', '--scenario')
    expect_error([str(bag), '--k-e', '0.5'], capsys, 'give both --k-e and --k-mu')
    expect_error([str(bag), '--scenario', 'no_such_scenario'], capsys, 'unknown scenario')


def test_flags_override_run_json(full_bag: Path) -> None:
    data = inspect_bag(full_bag, k_e=0.4, k_mu=3.0).as_dict()
    assert data['gains'] == {'k_e': 0.4, 'k_mu': 3.0}
    assert data['gains_source'].startswith('run.json') and '--k-e' in data['gains_source']
    with pytest.raises(InspectError, match='run.json has no gains'):
        broken = full_bag.parent / 'broken'
        shutil.copytree(full_bag, broken)
        (broken.parent / 'broken.logs').mkdir()
        (broken.parent / 'broken.logs' / 'run.json').write_text('{"scenario": "x"}')
        inspect_bag(broken)
