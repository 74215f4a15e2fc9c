"""Helpers of the fault suite: `unicycle-tracking run` as a process, its children, deadlines."""

from __future__ import annotations

import os
from pathlib import Path
import shutil
import subprocess
import sys
import time
from typing import Callable

from procutil import alive, child_running, children_of, die_with_parent

__all__ = ['ROOT', 'RunProcess', 'alive', 'children_of', 'command', 'wait_for']

ROOT = Path(__file__).resolve().parents[2]


def command() -> list[str]:
    """Return the `unicycle-tracking` command (the installed one, else the module)."""
    exe = shutil.which('unicycle-tracking')
    return [exe] if exe else [sys.executable, '-m', 'unicycle_tracking.cli']




def wait_for(predicate: Callable[[], object], timeout: float, period: float = 0.05) -> bool:
    """Poll `predicate` until it holds or `timeout` s (steady clock) pass; return whether."""
    deadline = time.monotonic() + timeout
    while True:
        if predicate():
            return True
        if time.monotonic() >= deadline:
            return False
        time.sleep(period)


class RunProcess:
    """One `unicycle-tracking run ...` process, its output in a file."""

    def __init__(self, out: Path, args: list[str], env: dict[str, str] | None = None) -> None:
        self.out_path = out
        self._out = out.open('w+')
        self.proc = subprocess.Popen([*command(), 'run', *args], stdout=self._out,
                                     stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                     env=os.environ.copy() if env is None else env, cwd=ROOT,
                                     preexec_fn=die_with_parent)
        self.kids: list[int] = []

    def output(self) -> str:
        """Return everything the run printed so far."""
        if not self._out.closed:
            self._out.flush()
        return self.out_path.read_text(errors='replace')

    def child(self, name: str) -> int | None:
        """Return the pid of the run's child that runs the executable `name`, if any."""
        return child_running(self.proc.pid, name)

    def note_children(self) -> list[int]:
        """Remember the run's current children (to check later that none is left)."""
        self.kids = sorted(set(self.kids) | set(children_of(self.proc.pid)))
        return self.kids

    def close(self) -> None:
        """Kill the run if it still runs; wait until none of its children is left."""
        self.note_children()
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        wait_for(lambda: not any(alive(pid) for pid in self.kids), 10.0)
        self._out.close()
