"""`inspect` on bags like a real base's: the stop after the end, topics, early odometry.

The bags are written by hand with BagWriter: a reference along the x axis at 1 m/s from
t = 0 to 2 s (100 Hz), odometry at 50 Hz that starts 1 s before the reference (the robot at
rest before activation), follows the reference exactly, and after the end brakes at 2 m/s^2
(x = 2 + s - s^2 for s = t - 2 up to 0.5 s: 0.25 m), and commands stamped 4 ms after each
odometry, zero from the first one after the end. Expected numbers follow from that by hand.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from helpers.messages import S, T, TS, header as _header, odometry, vector3 as _vec

from unicycle_tracking.analysis.inspection import inspect_bag
from unicycle_tracking.bag import BagWriter
from unicycle_tracking.cli import main

T0 = 1_700_000_000 * S  # wall-clock stamps, as a real base's
ODOM = 'nav_msgs/msg/Odometry'
TWIST = 'geometry_msgs/msg/TwistStamped'


def robot(t: float) -> tuple[float, float]:
    """Return (x, v) of the robot at reference time t (s)."""
    if t <= 0.0:
        return 0.0, 0.0
    if t <= 2.0:
        return t, 1.0
    s = min(t - 2.0, 0.5)
    return 2.0 + s - s * s, 1.0 - 2.0 * s


def write_bag(path: Path, topics: dict[str, tuple[str, str]], *, stop: bool = True) -> Path:
    """Write the bag; topics maps a role (odom, reference, cmd_vel, truth) to (name, type)."""
    with BagWriter(path) as bag:
        for name, msgtype in topics.values():
            bag.add_topic(name, msgtype)

        def put(role: str, log_ns: int, msg: Any) -> None:
            if role in topics:
                name, msgtype = topics[role]
                bag.write(name, log_ns, bytes(TS.serialize_cdr(msg, msgtype)))

        for k in range(201):  # the reference, 0 ... 2 s
            ns = T0 + k * S // 100
            put('reference', ns, odometry(ns, k / 100, v=1.0))
        for k in range(-50, 151):  # odometry, -1 ... 3 s
            ns = T0 + k * S // 50
            x, v = robot(k / 50)
            put('odom', ns, odometry(ns, x, v=v))
            put('truth', ns, odometry(ns, x, v=v))
            command = 0.0 if (stop and k > 100) else (1.0 if k >= 0 else 0.0)
            put('cmd_vel', ns + 4_000_000, T[TWIST](
                header=_header(ns + 4_000_000, 'base_link'),
                twist=T['geometry_msgs/msg/Twist'](linear=_vec(command), angular=_vec())))
    return path


STACK = {'odom': ('/odom', ODOM), 'reference': ('/reference', ODOM),
         'cmd_vel': ('/cmd_vel', TWIST)}


def test_the_end_of_the_run_says_when_the_robot_was_stopped(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / 'run', STACK)
    data = inspect_bag(bag, k_e=0.5, k_mu=3.3).as_dict()
    end = data['end']
    assert end['reference_end_t'] == pytest.approx(2.0)
    # The first odometry after the end is at 2.02 s; its command 4 ms later.
    assert end['stop_t'] == pytest.approx(2.024) and end['stop_delay_s'] == pytest.approx(0.024)
    assert end['driving_after_end'] == 0
    assert end['moved_after_end_m'] == pytest.approx(0.25, abs=1e-12)
    assert end['odom_after_end'] == 50
    assert not any('zero command' in w for w in data['warnings'])


def test_a_run_left_on_its_last_command_is_a_warning(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / 'run', STACK, stop=False)
    assert main(['inspect', str(bag), '--k-e', '0.5', '--k-mu', '3.3']) == 0
    out = capsys.readouterr().out
    # The commands answering the 50 odometry samples past the end kept asking for 1 m/s.
    assert 'NO zero command after it (50 non-zero commands after it)' in out
    assert 'warning: no zero command after the reference ended; the robot moved 0.250 m' in out


def test_the_table_reports_the_stop(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / 'run', STACK)
    assert main(['inspect', str(bag), '--k-e', '0.5', '--k-mu', '3.3']) == 0
    out = capsys.readouterr().out
    assert ('end       the reference ended at t = 2.00 s; zero commanded at t = 2.024 s '
            '(24 ms later); the robot moved 0.250 m after the end (odometry)') in out



# ---------------------------------------------------------------------------------------
# Which topics: run.json's, else found by type; flags replace single ones.

BASE = {'odom': ('/diff_drive_controller/odom', ODOM), 'reference': ('/reference', ODOM),
        'cmd_vel': ('/diff_drive_controller/cmd_vel', TWIST)}


def run_json(bag: Path, topics: dict[str, str]) -> None:
    folder = bag.parent / f'{bag.name}.logs'
    folder.mkdir()
    (folder / 'run.json').write_text(json.dumps({
        'scenario': 'real_base', 'scenario_file': '/nonexistent.yaml', 'realtime': True,
        'gains': {'k_e': 0.5, 'k_mu': 3.3}, 'topics': topics}))


def test_inspect_takes_its_topics_from_run_json(tmp_path: Path,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    # A real-base run's bag, with remapped topics, and no topic flags.
    bag = write_bag(tmp_path / 'run', {**BASE, 'truth': ('/base/ground_truth', ODOM)})
    run_json(bag, {'odom': BASE['odom'][0], 'reference': '/reference',
                   'reference_accel': '/reference/accel', 'cmd_vel': BASE['cmd_vel'][0]})
    assert main(['inspect', str(bag), '--json']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['topics_used']['odom'] == '/diff_drive_controller/odom'
    assert data['topics_used']['cmd_vel'] == '/diff_drive_controller/cmd_vel'
    assert data['topics_source'] == 'run.json'
    # A flag replaces just its topic.
    assert main(['inspect', str(bag), '--json', '--odom-topic', '/base/ground_truth']) == 0
    data = json.loads(capsys.readouterr().out)
    assert data['topics_used']['odom'] == '/base/ground_truth'
    assert data['topics_used']['cmd_vel'] == '/diff_drive_controller/cmd_vel'
    assert data['topics_source'] == 'run.json + command line'


def test_without_run_json_the_topics_are_found_by_type(tmp_path: Path,
                                                       capsys: pytest.CaptureFixture[str]
                                                       ) -> None:
    bag = write_bag(tmp_path / 'run', BASE)
    assert main(['inspect', str(bag), '--k-e', '0.5', '--k-mu', '3.3']) == 0
    out = capsys.readouterr().out
    assert ('topics    odom /diff_drive_controller/odom, reference /reference, cmd_vel '
            '/diff_drive_controller/cmd_vel (found by type in the bag)') in out
    # Odometry every 20 ms from 0 s to the reference's end (2 s): 2 / 0.02 + 1.
    assert 'samples 101' in out


def test_two_odometry_topics_without_run_json_need_a_flag(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / 'run', {**BASE, 'truth': ('/base/ground_truth', ODOM)})
    assert main(['inspect', str(bag), '--k-e', '0.5', '--k-mu', '3.3']) == 2
    err = capsys.readouterr().err
    assert err.strip() == (f'error: {bag}: the bag has several odometry topics '
                           '(/base/ground_truth, /diff_drive_controller/odom) and no run.json: '
                           'choose one with --odom-topic')
    assert main(['inspect', str(bag), '--k-e', '0.5', '--k-mu', '3.3', '--odom-topic',
                 '/base/ground_truth']) == 0
    assert 'odom /base/ground_truth' in capsys.readouterr().out


def test_among_several_odometry_topics_odom_is_the_default(tmp_path: Path) -> None:
    bag = write_bag(tmp_path / 'run', {**STACK, 'truth': ('/base/ground_truth', ODOM)})
    inspection = inspect_bag(bag, k_e=0.5, k_mu=3.3)
    assert inspection.names.odom == '/odom' and inspection.topics_source == 'by type'


# ---------------------------------------------------------------------------------------
# Odometry before the trajectory started is not a fault.

def test_odometry_before_and_after_the_trajectory_is_reported_apart(
        tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = write_bag(tmp_path / 'run', STACK)
    data = inspect_bag(bag, k_e=0.5, k_mu=3.3).as_dict()
    health = data['health']
    # Odometry every 20 ms from -1 s: 50 samples before 0; past the end at 2 s nothing is
    # tracked (the trajectory has ended), so 2.02 ... 3.0 s: 50 after.
    assert (health['odom_before_reference'], health['odom_after_reference'],
            health['missing_reference']) == (50, 50, 0)
    assert not any('had no reference' in w for w in data['warnings'])
    assert main(['inspect', str(bag), '--k-e', '0.5', '--k-mu', '3.3']) == 0
    out = capsys.readouterr().out
    assert ('not tracked: 50 odometry samples before the trajectory started, 50 after it '
            'ended') in out
