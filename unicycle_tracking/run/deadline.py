"""A deadline on ROS initialisation, which can block for ever inside rcl.

A ROS process killed while it held a Fast DDS shared-memory lock (the port semaphore
`/dev/shm/sem.fastrtps_port*`, after a SIGSTOP then a SIGKILL) can leave it taken; every new
participant on that domain then blocks in node creation, inside C, where no Python
exception reaches. `ros_init_deadline` therefore runs a watchdog thread: if the block has
not finished within the deadline, it prints what happened, the likely cause and the fix,
and ends the process with status 1 (os._exit: the blocked thread cannot be unwound).
"""

from __future__ import annotations

from collections.abc import Iterator
import contextlib
import os
import sys
import threading
from typing import IO

__all__ = ['INIT_TIMEOUT_ENV', 'ros_init_deadline', 'init_timeout']

INIT_TIMEOUT_ENV = 'UNICYCLE_TRACKING_INIT_TIMEOUT'
DEFAULT_INIT_TIMEOUT = 30.0  # s: Fast DDS needs a few on a loaded VM, never this long


def init_timeout() -> float:
    """Return the deadline (s): $UNICYCLE_TRACKING_INIT_TIMEOUT, else 30."""
    text = os.environ.get(INIT_TIMEOUT_ENV, '')
    try:
        value = float(text) if text.strip() else DEFAULT_INIT_TIMEOUT
    except ValueError:
        value = DEFAULT_INIT_TIMEOUT
    return value if value > 0.0 else DEFAULT_INIT_TIMEOUT


def stale_lock_hint(domain: str) -> str:
    return (f'the usual cause is a stale Fast DDS shared-memory lock on ROS_DOMAIN_ID={domain}, '
            'left by a ROS process that was killed while holding it. Once no ROS process is '
            'running on this host, clear the shared-memory files (`fastdds shm clean`, or rm '
            '/dev/shm/fastrtps_* /dev/shm/sem.fastrtps_*) and run again; '
            f'{INIT_TIMEOUT_ENV}=S sets this deadline')


@contextlib.contextmanager
def ros_init_deadline(what: str, domain: str, *, timeout: float | None = None,
                      out: IO[str] | None = None) -> Iterator[None]:
    """Run the block (a ROS initialisation) under a deadline; exit 1 with the fix past it."""
    limit = init_timeout() if timeout is None else timeout
    done = threading.Event()

    def watch() -> None:
        if done.wait(limit):
            return
        stream = out or sys.stderr
        print(f'error: {what} did not finish within {limit:g} s; {stale_lock_hint(domain)}',
              file=stream, flush=True)
        os._exit(1)

    watchdog = threading.Thread(target=watch, name='ros-init-deadline', daemon=True)
    watchdog.start()
    try:
        yield
    finally:
        done.set()
