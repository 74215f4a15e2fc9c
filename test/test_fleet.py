"""Several robots on one ROS domain: `fleet`, namespaced runs, and inspect per robot.

Three kinematic robots run at once in real time, in /r1, /r2 and /r3 of one domain, from one
fleet file. r1 and r2 are anchored (`anchor_to_robot`, given in namespaced sections of the
scenario), r3 is not; r2's recorder also records r1's topics, so one bag holds two anchored
robots. The fleet is stopped with SIGINT while they track. Each robot must then have been
tracked as a robot alone is, its own statuses only, and its last command must be zero.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip('rclpy')

from rosbags.highlevel import AnyReader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from unicycle_tracking.analysis.inspection import SeveralRobotsError, inspect_bag  # noqa: E402
from unicycle_tracking.core.params.scenario import load_scenario  # noqa: E402
from unicycle_tracking.core.sim.pure import StartPose, simulate_sampled  # noqa: E402

from helpers.proc import alive, children_of, die_with_parent  # noqa: E402

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]
STARTS = {'r1': (1.2, 1.2, 0.3), 'r2': (20.0, 20.0, 1.0), 'r3': (-1.0, 0.5, 0.0)}
TRACKED = 7.0  # seconds of tracking before the SIGINT (run prints t at a quarter of its run)
R1_TOPICS = ['/r1/odom', '/r1/reference', '/r1/reference/accel', '/r1/cmd_vel',
             '/r1/tracking/state', '/r1/reference_trajectory/status']


def command() -> list[str]:
    exe = shutil.which('unicycle-tracking')
    return [exe] if exe else [sys.executable, '-m', 'unicycle_tracking.cli']


def write_files(tmp_path: Path) -> Path:
    scenario = tmp_path / 'fleet_scenario.yaml'
    scenario.write_text((ROOT / 'config' / 'curvilinear.yaml').read_text() + ''.join(
        f'/{name}/tracking_controller:\n  ros__parameters:\n    anchor_to_robot: true\n'
        for name in ('r1', 'r2')))
    robots = []
    for name, start in STARTS.items():
        robots.append(f'  - name: {name}\n    start: [{", ".join(map(str, start))}]\n')
        if name == 'r2':
            robots.append(f'    record_topics: [{", ".join(R1_TOPICS)}]\n')
    fleet = tmp_path / 'fleet.yaml'
    fleet.write_text(f'scenario: {scenario.name}\nduration: {4 * TRACKED:g}\n'
                     f'bag_dir: {tmp_path / "bags"}\nrobots:\n' + ''.join(robots))
    return fleet


def progress(text: str, name: str) -> float:
    """Return the latest 't = X s' progress of one robot in the fleet's output."""
    latest = -1.0
    for line in text.splitlines():
        if line.startswith(f'[{name}]') and ' t = ' in line and ' s of ' in line:
            latest = float(line.split(' t = ')[1].split(' s')[0])
    return latest


def last_command(bag: Path, topic: str) -> tuple[float, float]:
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        last = None
        for conn, _, raw in reader.messages(connections=conns):
            last = reader.deserialize(raw, conn.msgtype)
    assert last is not None, f'no {topic} in {bag}'
    return last.twist.linear.x, last.twist.angular.z


def first_pose(bag: Path, topic: str) -> tuple[float, float, float]:
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic == topic]
        for conn, _, raw in reader.messages(connections=conns):
            pose = reader.deserialize(raw, conn.msgtype).pose.pose
            q = pose.orientation
            return (pose.position.x, pose.position.y,
                    math.atan2(2 * q.w * q.z, 1 - 2 * q.z * q.z))
    raise AssertionError(f'no {topic} in {bag}')


def e_norm(inspection: object) -> tuple[np.ndarray, np.ndarray]:
    """Return (t, ||e||) while every robot tracked: the stop after the SIGINT is left out."""
    r = inspection.run.result  # type: ignore[attr-defined]
    t = np.asarray(r.t)
    tracked = t < TRACKED - 0.5
    return t[tracked], np.hypot(r.e_x, r.e_y)[tracked]


@pytest.mark.serial  # realtime robots side by side, each tracking as it does alone
def test_a_fleet_tracks_each_robot_alone_and_stops_them_all(tmp_path: Path) -> None:
    fleet = write_files(tmp_path)
    out = (tmp_path / 'fleet.out').open('w+')
    proc = subprocess.Popen([*command(), 'fleet', str(fleet)], stdout=out,
                            stderr=subprocess.STDOUT, cwd=tmp_path, preexec_fn=die_with_parent)

    def text() -> str:
        out.flush()
        out.seek(0)
        return out.read()

    kids: list[int] = []
    try:
        deadline = time.monotonic() + 120.0
        while time.monotonic() < deadline and proc.poll() is None and \
                min(progress(text(), name) for name in STARTS) < TRACKED:
            kids = children_of(proc.pid) or kids
            time.sleep(0.1)
        assert proc.poll() is None, text()
        assert min(progress(text(), name) for name in STARTS) >= TRACKED, text()
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=90) == 130, text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    output = text()
    assert 'fleet: r1 exit 130, r2 exit 130, r3 exit 130' in output, output
    assert not any(alive(pid) for pid in kids), kids  # every run is gone with the fleet
    bags = {p.name.rsplit('-', 1)[1]: p for p in (tmp_path / 'bags').iterdir()
            if not p.name.endswith('.logs')}
    assert sorted(bags) == sorted(STARTS), bags

    sc = load_scenario(ROOT / 'config' / 'curvilinear.yaml')
    own = {}
    for name, bag in bags.items():
        # The controller stops first: the robot's last command is zero.
        assert last_command(bag, f'/{name}/cmd_vel') == (0.0, 0.0), name
        own[name] = inspect_bag(bag)
        assert own[name].names.namespace == f'/{name}' and own[name].mode == 'realtime'
        anchored = [w for w in own[name].warnings if 'anchored to the robot' in w]
        # Each bag's /diagnostics holds every robot's statuses; only its own anchor counts.
        assert len(anchored) == (1 if name in ('r1', 'r2') else 0), (name, own[name].warnings)
        assert '(1 anchor on /diagnostics)' in ''.join(anchored) or name == 'r3'

    # Each plant starts where the fleet put it.
    for name, bag in bags.items():
        assert first_pose(bag, f'/{name}/odom') == pytest.approx(STARTS[name], abs=1e-9), name
    # Not anchored: r3's error starts at least at the pure simulator's e(0) from that start (a
    # stall at start-up under load lets the reference run ahead), and decays at k_e.
    t, e = e_norm(own['r3'])
    sim = simulate_sampled(sc.profile, sc.gains, StartPose(*STARTS['r3']), dt=sc.dt,
                           duration=2.0)
    assert e[0] > math.hypot(sim.e_x[0], sim.e_y[0]) - 0.02, e[0]
    late = t > 2.5
    rate = -np.polyfit(t[late], np.log(e[late]), 1)[0]
    assert rate == pytest.approx(sc.gains.k_e, rel=0.1), rate

    # Anchored: the reference starts on the robot, so the pure simulator's error is zero from
    # the start; a generator or a plant stalled at start-up under load lets the reference run
    # ahead of the robot by up to v_r (1.6 m/s) times the stall (0.8 s seen on a loaded host),
    # then the error decays at k_e. Another robot's anchor (r1 and r2 start 27 m apart) would
    # put it tens of metres off.
    for name in ('r1', 'r2'):
        t, e = e_norm(own[name])
        assert e.max() < 3.0, (name, e[0], e.max())
        assert e[-1] < max(0.05, e.max() * math.exp(-0.5 * sc.gains.k_e * (t[-1] - 2.5))), \
            (name, e[-1], e.max())

    # One bag, two anchored robots: r1 read from r2's bag is r1, as its own bag has it.
    r1_there = inspect_bag(bags['r2'], namespace='/r1')
    assert r1_there.names.odom == '/r1/odom'
    assert len([w for w in r1_there.warnings if 'anchored to the robot' in w]) == 1
    # Each bag's t = 0 is its own first tracked sample (r2's recorder may have heard r1 a
    # little later): compare on r1's stamps.
    t1, e1 = e_norm(own['r1'])
    t2, e2 = e_norm(r1_there)
    t2 = t2 + (r1_there.run.t0_ns - own['r1'].run.t0_ns) * 1e-9
    common = (t2 >= t1[0]) & (t2 <= t1[-1])
    assert common.sum() > 100, (t1[[0, -1]], t2[[0, -1]])
    assert np.abs(np.interp(t2[common], t1, e1) - e2[common]).max() < 0.01

    # Without run.json, the bag's topics show two robots: inspect takes each in turn.
    copy = tmp_path / 'copied' / bags['r2'].name
    shutil.copytree(bags['r2'], copy)
    with pytest.raises(SeveralRobotsError) as info:
        inspect_bag(copy, k_e=sc.gains.k_e, k_mu=sc.gains.k_mu)
    assert info.value.namespaces == ['/r1', '/r2']
    result = subprocess.run([*command(), 'inspect', str(copy), '--k-e', '0.5', '--k-mu', '3.3',
                             '--json'], capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    robots = json.loads(result.stdout)['robots']
    assert [r['namespace'] for r in robots] == ['/r1', '/r2']
    assert robots[0]['topics_used']['odom'] == '/r1/odom'
    assert robots[0]['tracking']['max_e'] == pytest.approx(r1_there.metrics.max_e, abs=1e-9)


def test_two_namespaces_share_an_exported_domain_and_one_is_refused_twice(
        tmp_path: Path) -> None:
    """Shared mode through the CLI: a second run of one namespace names the first."""
    from unicycle_tracking.run.domain import LEASE_ENV

    env = {k: v for k, v in os.environ.items() if k != LEASE_ENV}
    # A domain no test process holds: one of the explicit range beyond the leased 1-100.
    env['ROS_DOMAIN_ID'] = str(200 + os.getpid() % 30)
    args = [*command(), 'run', 'curvilinear', '--realtime', '--duration', '30',
            '--no-record']
    first = subprocess.Popen([*args, '--namespace', '/a'], env=env, stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True, preexec_fn=die_with_parent)
    try:
        deadline = time.monotonic() + 60
        lines = []
        assert first.stdout is not None
        while time.monotonic() < deadline:
            line = first.stdout.readline()
            lines.append(line)
            if line.startswith('launcher:') or not line:
                break
        assert any(line.startswith('launcher:') for line in lines), lines
        again = subprocess.run([*args, '--namespace', '/a'], env=env, capture_output=True,
                               text=True, timeout=60)
        assert again.returncode == 2, again.stdout + again.stderr
        assert (f'namespace /a on ROS_DOMAIN_ID={env["ROS_DOMAIN_ID"]} is in use by another '
                f'run on this host (pid {first.pid}:') in again.stderr, again.stderr
        alone = subprocess.run(args, env=env, capture_output=True, text=True, timeout=60)
        assert alone.returncode == 2 and 'is shared by namespaced runs' in alone.stderr \
            and '/a: pid' in alone.stderr, alone.stderr
    finally:
        first.send_signal(signal.SIGINT)
        try:
            first.wait(timeout=60)
        except subprocess.TimeoutExpired:
            first.kill()
            first.wait()
