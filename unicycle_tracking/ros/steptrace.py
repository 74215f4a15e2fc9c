"""Per-step timestamps of the lockstep loop, in every process, for finding where time goes.

Set UNICYCLE_TRACKING_STEP_TRACE to a folder and each node appends one row per event to a
preallocated array: (CLOCK_MONOTONIC ns, event code, the step's stamp ns). CLOCK_MONOTONIC
is one clock for every process on the host, so the rows of the plant, the generator and
the controller line up: a step's hops are the differences between them. At exit the node
writes `<folder>/<node name>-<pid>.npy` (a structured array; `load` reads a folder).

Unset (the default), `trace` is a no-op: the check is one global lookup per event.
Events (code, who, when):
  0 SEND        plant       publishes /clock and odom of step k (again, on a re-send)
  1 CMD         plant       receives the command answering step k
  2 CLOCK       generator   receives /clock k
  3 REFERENCE   generator   has published the reference and accel of step k
  4 ODOM        controller  receives odom k
  5 REFERENCE_IN controller receives the reference of step k
  6 COMMAND     controller  has published the command of step k
"""

from __future__ import annotations

import atexit
import os
from pathlib import Path
import time

import numpy as np

__all__ = ['EVENTS', 'ENV', 'StepTrace', 'load', 'start', 'trace']

ENV = 'UNICYCLE_TRACKING_STEP_TRACE'
EVENTS = ('send', 'cmd', 'clock', 'reference', 'odom', 'reference_in', 'command')
SEND, CMD, CLOCK, REFERENCE, ODOM, REFERENCE_IN, COMMAND = range(len(EVENTS))
DTYPE = np.dtype([('t_ns', np.int64), ('event', np.int8), ('stamp_ns', np.int64)])
CAPACITY = 1 << 20  # rows: 10^6 events (about 17 MB) before it stops recording


class StepTrace:
    """The rows of one process."""

    def __init__(self, path: Path, capacity: int = CAPACITY) -> None:
        self.path = path
        self.rows = np.zeros(capacity, dtype=DTYPE)
        self.count = 0

    def add(self, event: int, stamp_ns: int) -> None:
        if self.count < len(self.rows):
            self.rows[self.count] = (time.monotonic_ns(), event, stamp_ns)
            self.count += 1

    def write(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        np.save(self.path, self.rows[:self.count])


_trace: StepTrace | None = None


def start(node_name: str) -> None:
    """Begin tracing this process as `node_name` if UNICYCLE_TRACKING_STEP_TRACE is set."""
    global _trace
    folder = os.environ.get(ENV)
    if not folder or _trace is not None:
        return
    _trace = StepTrace(Path(folder) / f'{node_name}-{os.getpid()}.npy')
    atexit.register(_trace.write)


def trace(event: int, stamp_ns: int) -> None:
    """Record an event of step `stamp_ns` now (nothing unless tracing was started)."""
    if _trace is not None:
        _trace.add(event, stamp_ns)


def load(folder: Path) -> dict[str, np.ndarray]:
    """Return each traced node's rows, by node name (the file name without its pid)."""
    return {path.stem.rsplit('-', 1)[0]: np.load(path) for path in sorted(folder.glob('*.npy'))}
