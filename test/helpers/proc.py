"""Process helpers of the tests: children that cannot outlive the test process.

A test that starts `unicycle-tracking run` (or a node) owns that process. If the test
process itself dies (a CI timeout, a Ctrl-C that kills pytest before its fixtures run, the
stress runner stopping a run), the child must not go on: a lockstep run of 600 s sim time
would finish and write its bag, a realtime one would hold its ROS domain for its duration.
"""

from __future__ import annotations

import contextlib
import ctypes
from pathlib import Path
import shutil
import signal
import sys
import time
from typing import Callable

__all__ = ['alive', 'child_running', 'children_of', 'command', 'die_with_parent', 'wait_for']

PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> None:
    """In a child (Popen's preexec_fn): get `sig` when the parent dies (Linux prctl)."""
    with contextlib.suppress(Exception):
        ctypes.CDLL('libc.so.6', use_errno=True).prctl(PR_SET_PDEATHSIG, sig)


def children_of(pid: int) -> list[int]:
    """Return the pids whose parent is `pid`."""
    kids = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / 'stat').read_text().rsplit(')', 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                kids.append(int(entry.name))
    return kids


def child_running(parent: int, name: str) -> int | None:
    """Return the pid of the child of `parent` that runs the executable `name`, if any.

    Matched on the executable's file name: argv[0], the script after the interpreter, or
    `ros2 run pkg name`. Never on a substring of the command line: the plant names its
    peers (`wait_for_nodes:=[...,reference_generator,...]`), and once pids wrap around
    (pid_max is 32768 here) the plant may be listed before the generator.
    """
    for pid in children_of(parent):
        try:
            argv = (Path('/proc') / str(pid) / 'cmdline').read_bytes().split(b'\0')
        except OSError:
            continue
        if name.encode() in [arg.rsplit(b'/', 1)[-1] for arg in argv[:4]]:
            return pid
    return None


def alive(pid: int) -> bool:
    """Whether `pid` exists and is not a zombie."""
    try:
        state = (Path('/proc') / str(pid) / 'stat').read_text().rsplit(')', 1)[1].split()[0]
    except OSError:
        return False
    return state != 'Z'


def command() -> list[str]:
    """Return the `unicycle-tracking` command (the installed one, else the module)."""
    exe = shutil.which('unicycle-tracking')
    return [exe] if exe else [sys.executable, '-m', 'unicycle_tracking.cli']


def wait_for(predicate: Callable[[], object], timeout: float, period: float = 0.05) -> bool:
    """Poll `predicate` until it holds or `timeout` s (steady clock) pass; return whether.

    No spinning: a predicate on ROS state relies on DDS's own threads, or spins itself.
    """
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(period)
