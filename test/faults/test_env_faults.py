"""Fault suite: environments. A localhost run sends no RTPS to the user's ROS_STATIC_PEERS.

Unless --network is given, every child of `run` and the run's own watcher get
ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and no ROS_STATIC_PEERS. The live test listens on a
loopback address given as the static peer, where Fast DDS would send its participant
announcements (RTPS) if the peer leaked; a participant that does get the peer shows that
the listener hears them.
"""

from __future__ import annotations

import os
from pathlib import Path
import socket
import subprocess
import sys
from typing import Any

import pytest

from helpers.runs import RunProcess, wait_for

from unicycle_tracking.core.params.scenario import load_scenario, resolve_scenario_path
from unicycle_tracking.run.domain import DomainLease
from unicycle_tracking.run.execute import child_environment
from unicycle_tracking.run.plan import RunOptions, plan_run

PEER = '127.0.0.2'  # a loopback address: the sniffed traffic never leaves this host
USER_ENV = {'ROS_STATIC_PEERS': PEER, 'ROS_AUTOMATIC_DISCOVERY_RANGE': 'SUBNET',
            'HOME': '/root'}


def plan(network: bool) -> Any:
    options = RunOptions(resolve_scenario_path('curvilinear'), 'curvilinear', network=network)
    return plan_run(options, load_scenario('curvilinear'), domain_id=7)


def test_a_localhost_plan_strips_static_peers_and_forces_localhost() -> None:
    env = child_environment(plan(network=False), USER_ENV)
    assert 'ROS_STATIC_PEERS' not in env
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['ROS_DOMAIN_ID'] == '7' and env['HOME'] == '/root'  # the rest is kept


def test_a_network_plan_keeps_the_users_peers() -> None:
    env = child_environment(plan(network=True), USER_ENV)
    assert env['ROS_STATIC_PEERS'] == PEER  # a real base may need them
    assert 'ROS_AUTOMATIC_DISCOVERY_RANGE' not in env  # the user's LOCALHOST is dropped


def test_the_watcher_initialises_rcl_without_static_peers(monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    pytest.importorskip('rclpy')
    from unicycle_tracking.run.watch import node as watcher

    seen: list[tuple[str | None, str | None]] = []
    real_init = watcher.rclpy.init

    def spy_init(**kwargs: Any) -> None:
        seen.append((os.environ.get('ROS_STATIC_PEERS'),
                     os.environ.get('ROS_AUTOMATIC_DISCOVERY_RANGE')))
        real_init(**kwargs)

    monkeypatch.setattr(watcher.rclpy, 'init', spy_init)
    monkeypatch.setenv('ROS_STATIC_PEERS', PEER)
    monkeypatch.setenv('ROS_AUTOMATIC_DISCOVERY_RANGE', 'SUBNET')
    from unicycle_tracking.run.watch import GraphWatcher

    watch = GraphWatcher(plan(network=False))
    watch.close()
    assert seen == [(None, 'LOCALHOST')]
    # The test's own environment is restored exactly.
    assert os.environ['ROS_STATIC_PEERS'] == PEER
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'SUBNET'


class Listener:
    """UDP sockets on PEER at the metatraffic unicast ports of participants 0-3 of a domain."""

    def __init__(self, domain: int) -> None:
        self.sockets = []
        for participant in range(4):
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            sock.bind((PEER, 7400 + 250 * domain + 10 + 2 * participant))
            sock.setblocking(False)
            self.sockets.append(sock)
        self.rtps = 0

    def poll(self) -> int:
        for sock in self.sockets:
            while True:
                try:
                    data = sock.recv(65536)
                except BlockingIOError:
                    break
                self.rtps += data[:4] == b'RTPS'
        return self.rtps

    def close(self) -> None:
        for sock in self.sockets:
            sock.close()


def environ(pid: int) -> dict[str, str]:
    raw = (Path('/proc') / str(pid) / 'environ').read_bytes()
    return dict(item.split('=', 1) for item in raw.decode(errors='replace').split('\0')
                if '=' in item)


@pytest.mark.ros
def test_a_localhost_run_sends_no_rtps_to_a_static_peer(tmp_path: Path) -> None:
    pytest.importorskip('rclpy')
    # A domain of its own, not this test process's: a participant an earlier test of this
    # process left in that domain would hold the ports the listener binds.
    lease = DomainLease.take(None)
    listener = Listener(lease.domain)
    try:
        env = {**os.environ, **USER_ENV}
        lease.export(env)
        run = RunProcess(tmp_path / 'run.out', ['curvilinear', '--duration', '10',
                                                '--bag-dir', str(tmp_path / 'bags')], env)
        seen: dict[str, dict[str, str]] = {}
        try:
            names = ('recorder', 'reference_generator', 'tracking_controller',
                     'kinematic_plant')

            def look() -> bool:
                for name in names:
                    pid = run.child(name)
                    if pid is not None and name not in seen:
                        try:
                            seen[name] = environ(pid)
                        except OSError:
                            pass
                listener.poll()
                return len(seen) == len(names) or run.proc.poll() is not None

            assert wait_for(look, 120.0), run.output()
            assert run.proc.wait(timeout=180) == 0, run.output()
            listener.poll()
        finally:
            run.close()
        assert sorted(seen) == sorted(names), (sorted(seen), run.output())
        for name, child_env in seen.items():
            assert 'ROS_STATIC_PEERS' not in child_env, name
            assert child_env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST', name
        assert listener.rtps == 0, f'{listener.rtps} RTPS packets reached the static peer'
        assert 'unset: ROS_STATIC_PEERS' in run.output()
        # Control: a participant that has the peer does announce itself to it.
        code = 'import rclpy, time; rclpy.init(); rclpy.create_node("control"); time.sleep(30)'
        control = subprocess.Popen([sys.executable, '-c', code], env=env)
        try:
            assert wait_for(lambda: listener.poll() > 0, 30.0), 'the listener hears nothing'
        finally:
            control.kill()
            control.wait()
    finally:
        listener.close()
        lease.release()
