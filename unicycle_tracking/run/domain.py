"""ROS domains for runs and tests: each takes one no other run on this host holds (a flock).

A lock file per domain under LOCK_DIR is held (flock) for as long as the domain is in use,
so parallel runs and test processes never share a domain, and a simulation's traffic never
meets another's. The holder writes its pid and command line into the file, so a run refused
a busy domain can name the run that has it. The kernel drops the lock when the holder dies,
however it dies. A holder may hand its domain down to its children (a test process to the
`run` it starts) by exporting LEASE_ENV = "DOMAIN:PID" beside ROS_DOMAIN_ID.

Several robots may share one exported domain, each in its own namespace (shared mode): a
realtime run in a namespace holds the domain's lock *shared*, and a lock of its namespace
exclusively. So two runs of one namespace are refused, naming the holder, and so is a run
that needs the domain alone: one in the root namespace, or in lockstep, whose /clock is the
domain's (two lockstep robots would step each other's sim time).
"""

from __future__ import annotations

import contextlib
import fcntl
import os
from pathlib import Path
import random
import sys
from typing import IO, Iterator

from .plan import RunError

__all__ = ['DOMAIN_RANGE', 'LEASE_ENV', 'LOCK_DIR', 'DomainBusyError', 'DomainLease',
           'domain_lease', 'parse_domain_id']

LOCK_DIR = Path('/tmp/unicycle_tracking-domains')
# Leased automatically; an explicit ROS_DOMAIN_ID may be any valid id (0-232 for Fast DDS's
# default port mapping on Linux).
DOMAIN_RANGE = range(1, 101)
MAX_DOMAIN_ID = 232
LEASE_ENV = 'UNICYCLE_TRACKING_DOMAIN_LEASE'


class DomainBusyError(RunError):
    """The ROS domain asked for is held by another run on this host."""


def parse_domain_id(text: str) -> int:
    """Return the ROS_DOMAIN_ID in `text`, or raise RunError with a one-line reason."""
    try:
        value = int(text.strip(), 10)
    except ValueError:
        raise RunError(f'ROS_DOMAIN_ID={text!r} is not a whole number (use 0-{MAX_DOMAIN_ID}, '
                       'or unset it to lease a free one)') from None
    if not 0 <= value <= MAX_DOMAIN_ID:
        raise RunError(f'ROS_DOMAIN_ID={value} is out of range (0-{MAX_DOMAIN_ID})')
    return value


class DomainLease:
    """A held lock on one ROS domain; release() (or process exit) frees it."""

    def __init__(self, domain: int, handle: IO[str] | None,
                 namespace_handle: IO[str] | None = None) -> None:
        self.domain = domain
        self._handle: IO[str] | None = handle
        self._namespace_handle = namespace_handle

    @classmethod
    def try_take(cls, domain: int) -> DomainLease | None:
        """Take `domain` if no one holds it; None if it is busy."""
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        path = LOCK_DIR / f'{domain}.lock'
        handle = path.open('a+')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            return None
        handle.seek(0)
        handle.truncate()
        handle.write(f'pid {os.getpid()}: {" ".join(sys.argv)[:300]}\n')
        handle.flush()
        return cls(domain, handle)

    @classmethod
    def try_share(cls, domain: int, namespace: str) -> DomainLease:
        """Take `domain` shared with runs of other namespaces (DomainBusyError if refused)."""
        LOCK_DIR.mkdir(parents=True, exist_ok=True)
        handle = (LOCK_DIR / f'{domain}.lock').open('a+')
        try:
            fcntl.flock(handle, fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            handle.close()
            raise DomainBusyError(
                f'ROS_DOMAIN_ID={domain} is held alone by another run on this host '
                f'({cls.holder(domain) or "another process"}): a run in the root namespace '
                'or in lockstep does not share its domain') from None
        path = _namespace_lock(domain, namespace)
        own = path.open('a+')
        try:
            fcntl.flock(own, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            own.close()
            handle.close()
            raise DomainBusyError(
                f'namespace {namespace} on ROS_DOMAIN_ID={domain} is in use by another run on '
                f'this host ({_read(path) or "another process"}): give each robot its own '
                'namespace') from None
        own.seek(0)
        own.truncate()
        own.write(f'pid {os.getpid()}: {" ".join(sys.argv)[:300]}\n')
        own.flush()
        return cls(domain, handle, own)

    @staticmethod
    def sharers(domain: int) -> list[str]:
        """Return the holders of the namespaces that share `domain` now (shared mode)."""
        found = []
        for path in sorted(LOCK_DIR.glob(f'{domain}@*.lock')):
            with contextlib.suppress(OSError), path.open('a+') as handle:
                try:
                    fcntl.flock(handle, fcntl.LOCK_SH | fcntl.LOCK_NB)
                except BlockingIOError:
                    found.append(f'{_namespace_of(path)}: {_read(path)}')
                    continue
                fcntl.flock(handle, fcntl.LOCK_UN)
        return found

    @classmethod
    def inherited(cls, domain: int) -> bool:
        """Whether an ancestor holds `domain` and handed it down through LEASE_ENV."""
        mark = os.environ.get(LEASE_ENV, '')
        owner = mark.partition(':')[2]
        return (mark.partition(':')[0] == str(domain) and owner.isdigit()
                and cls.holder(domain).startswith(f'pid {owner}:')
                and Path(f'/proc/{owner}').exists())

    def export(self, environ: dict[str, str] | os._Environ[str]) -> None:
        """Hand this lease down: set ROS_DOMAIN_ID and LEASE_ENV in `environ`."""
        environ['ROS_DOMAIN_ID'] = str(self.domain)
        environ[LEASE_ENV] = f'{self.domain}:{os.getpid()}'

    @staticmethod
    def holder(domain: int) -> str:
        """Describe who holds `domain` (from its lock file), or '' if unknown."""
        with contextlib.suppress(OSError):
            return (LOCK_DIR / f'{domain}.lock').read_text().strip()
        return ''

    @classmethod
    def take(cls, requested: str | None = None, *, share_as: str | None = None) -> DomainLease:
        """Take the requested domain (refused if busy), or any free one of DOMAIN_RANGE.

        With `share_as` (a namespace), a requested domain is taken in shared mode.
        """
        if requested is not None and requested.strip():
            domain = parse_domain_id(requested)
            if cls.inherited(domain):
                return cls(domain, None)
            if share_as is not None:
                return cls.try_share(domain, share_as)
            lease = cls.try_take(domain)
            if lease is None:
                sharers = cls.sharers(domain)
                if sharers:
                    raise DomainBusyError(
                        f'ROS_DOMAIN_ID={domain} is shared by namespaced runs on this host '
                        f'({"; ".join(sharers)}): this run needs the domain alone (it is in '
                        'the root namespace, or in lockstep, whose /clock is global); run it '
                        'in real time with --namespace, or unset ROS_DOMAIN_ID')
                holder = cls.holder(domain) or 'another process'
                raise DomainBusyError(
                    f'ROS_DOMAIN_ID={domain} is in use by another run on this host ({holder}); '
                    'unset ROS_DOMAIN_ID to lease a free domain, or choose another')
            return lease
        candidates = list(DOMAIN_RANGE)
        random.SystemRandom().shuffle(candidates)
        for domain in candidates:
            lease = cls.try_take(domain)
            if lease is not None:
                return lease
        raise RunError(f'no free ROS domain in {DOMAIN_RANGE.start}-{DOMAIN_RANGE.stop - 1}: '
                       'too many runs at once')

    def release(self) -> None:
        """Free the domain (idempotent)."""
        if self._namespace_handle is not None:
            fcntl.flock(self._namespace_handle, fcntl.LOCK_UN)
            self._namespace_handle.close()
            self._namespace_handle = None
        if self._handle is not None:
            fcntl.flock(self._handle, fcntl.LOCK_UN)
            self._handle.close()
            self._handle = None


def _namespace_lock(domain: int, namespace: str) -> Path:
    return LOCK_DIR / f"{domain}@{namespace.strip('/').replace('/', '@')}.lock"


def _namespace_of(path: Path) -> str:
    return '/' + path.stem.partition('@')[2].replace('@', '/')


def _read(path: Path) -> str:
    with contextlib.suppress(OSError):
        return path.read_text().strip()
    return ''


@contextlib.contextmanager
def domain_lease(requested: str | None, *, share_as: str | None = None) -> Iterator[int]:
    """Yield the ROS_DOMAIN_ID to use, held for the block: the user's, or a free one.

    With `share_as` (a namespace), a requested domain is shared with other namespaces.
    """
    lease = DomainLease.take(requested, share_as=share_as)
    try:
        yield lease.domain
    finally:
        lease.release()
