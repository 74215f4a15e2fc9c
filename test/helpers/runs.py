"""`unicycle-tracking run` as a process of a test: its output in a file, its children."""

from __future__ import annotations

import os
from pathlib import Path
import subprocess

from .proc import alive, child_running, children_of, command, die_with_parent, wait_for

__all__ = ['ROOT', 'RunProcess', 'alive', 'children_of', 'command', 'wait_for']

ROOT = Path(__file__).resolve().parents[2]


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
