"""Fault suite: ROS domains. An explicit domain is leased too; a busy or bad one is refused."""

from __future__ import annotations

import os
from pathlib import Path
import subprocess
import sys

import pytest

from unicycle_tracking.run.domain import (
    LEASE_ENV, DomainBusyError, DomainLease, parse_domain_id)
from unicycle_tracking.run.plan import RunError

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize('text', ['abc', '-1', '300', '1.5', ''])
def test_a_bad_domain_id_is_one_line(text: str) -> None:
    if not text:
        assert DomainLease.take(text).domain in range(1, 101)  # empty: lease a free one
        return
    with pytest.raises(RunError) as info:
        parse_domain_id(text)
    assert 'ROS_DOMAIN_ID' in str(info.value) and '\n' not in str(info.value)


def test_a_busy_explicit_domain_is_refused_naming_the_holder(monkeypatch: pytest.MonkeyPatch
                                                             ) -> None:
    monkeypatch.delenv(LEASE_ENV, raising=False)
    first = DomainLease.take(None)
    try:
        with pytest.raises(DomainBusyError) as info:
            DomainLease.take(str(first.domain))
        assert f'ROS_DOMAIN_ID={first.domain} is in use' in str(info.value)
        assert f'pid {os.getpid()}' in str(info.value)
    finally:
        first.release()
    again = DomainLease.take(str(first.domain))  # free once released
    again.release()


def test_a_lease_handed_down_to_a_child_is_accepted_there(monkeypatch: pytest.MonkeyPatch
                                                          ) -> None:
    lease = DomainLease.take(None)
    try:
        env = dict(os.environ)
        lease.export(env)
        code = ('from unicycle_tracking.run.domain import DomainLease; import os; '
                'print(DomainLease.take(os.environ["ROS_DOMAIN_ID"]).domain)')
        child = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                               text=True, timeout=60, cwd=ROOT, check=False)
        assert child.returncode == 0, child.stderr
        assert int(child.stdout) == lease.domain
        env.pop(LEASE_ENV)  # the same domain without the hand-down: busy
        child = subprocess.run([sys.executable, '-c', code], env=env, capture_output=True,
                               text=True, timeout=60, cwd=ROOT, check=False)
        assert child.returncode != 0 and 'DomainBusyError' in child.stderr
    finally:
        lease.release()


def test_run_with_a_busy_or_bad_domain_exits_2_in_one_line(tmp_path: Path) -> None:
    lease = DomainLease.take(None)
    try:
        for domain, expected in ((str(lease.domain), 'is in use by another run'),
                                 ('abc', 'is not a whole number'), ('300', 'out of range')):
            env = {k: v for k, v in os.environ.items() if k != LEASE_ENV}
            env['ROS_DOMAIN_ID'] = domain
            done = subprocess.run(
                [sys.executable, '-m', 'unicycle_tracking.cli', 'run', 'curvilinear',
                 '--duration', '0.1', '--bag-dir', str(tmp_path)],
                env=env, capture_output=True, text=True, timeout=60, cwd=ROOT, check=False)
            assert done.returncode == 2, (domain, done.stdout, done.stderr)
            lines = done.stderr.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith('error: ') and expected in lines[0]
            assert 'Traceback' not in done.stdout + done.stderr
    finally:
        lease.release()


def free_domain() -> int:
    """Return a domain no one holds now (leased, then released at once)."""
    lease = DomainLease.take(None)
    lease.release()
    return lease.domain


def test_namespaces_share_a_domain_and_one_namespace_is_refused_twice(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv(LEASE_ENV, raising=False)
    domain = free_domain()
    r1 = DomainLease.take(str(domain), share_as='/r1')
    r2 = DomainLease.take(str(domain), share_as='/fleet/r2')
    try:
        with pytest.raises(DomainBusyError) as info:
            DomainLease.take(str(domain), share_as='/r1')
        assert str(info.value).startswith(
            f'namespace /r1 on ROS_DOMAIN_ID={domain} is in use by another run on this host '
            f'(pid {os.getpid()}:')
        # A run that needs the domain alone (the root namespace, lockstep) names the sharers.
        with pytest.raises(DomainBusyError) as info:
            DomainLease.take(str(domain))
        message = str(info.value)
        assert f'ROS_DOMAIN_ID={domain} is shared by namespaced runs' in message
        assert '/fleet/r2: pid' in message and '/r1: pid' in message
        assert DomainLease.sharers(domain) and len(DomainLease.sharers(domain)) == 2
    finally:
        r1.release()
        r2.release()
    assert DomainLease.sharers(domain) == []  # released: the namespace files are free again
    alone = DomainLease.take(str(domain))
    try:
        with pytest.raises(DomainBusyError, match='is held alone by another run'):
            DomainLease.take(str(domain), share_as='/r3')
    finally:
        alone.release()
