"""Process helpers of the tests: children that cannot outlive the test process.

A test that starts `unicycle-tracking run` (or a node) owns that process. If the test
process itself dies (a CI timeout, a Ctrl-C that kills pytest before its fixtures run, the
stress runner stopping a run), the child must not go on: a lockstep run of 600 s sim time
would finish and write its bag, a realtime one would hold its ROS domain for its duration.
"""

from __future__ import annotations

import contextlib
import ctypes
import signal

__all__ = ['die_with_parent']

PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """In a child (Popen's preexec_fn): get `sig` when the parent dies (Linux prctl)."""
    with contextlib.suppress(Exception):
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(PR_SET_PDEATHSIG, sig)
