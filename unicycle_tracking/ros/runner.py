"""Running nodes: the EventsExecutor loop, periodic tickers, and orderly shutdown on signals.

Two facts of this rclpy (7.1, from the Jazzy wheels) shape this module:
- `rclpy.experimental.EventsExecutor` is 3-5x faster than SingleThreadedExecutor, but its
  timers never fire here (and spin at 100 % CPU). Periodic work therefore runs from Tickers:
  the loop below calls `spin_once(timeout)` with the timeout set to the next tick, on the
  spinning thread, so every rclpy call stays on one thread.
- rclpy's own signal handlers shut the context down before node code runs, so a node could
  not publish its last message (the controller's zero command). SIGINT and SIGTERM only set
  a flag here; the loop sees it within 0.1 s and returns, and the node's `on_exit()` runs
  while the context is still valid.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
import math
import os
import signal
import sys
import time
from types import FrameType
from typing import Callable, Iterable, Iterator, Sequence

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import Executor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..bag.errors import BagError
from ..core.errors import CoreError

__all__ = ['PARENT_GONE', 'NodeStack', 'Ticker', 'private_context', 'run_node', 'spin_until']

# Raised by rclpy when an override does not fit a declared parameter's type or range.
ParameterException = (InvalidParameterTypeException, InvalidParameterValueException)

IDLE_WAKE = 0.1
# `unicycle-tracking run` has the kernel send this to the nodes that should outlive it by a
# grace (the recorder, to record the controller's zero command) if it dies, even by SIGKILL.
PARENT_GONE = signal.SIGUSR1
LINGER_DRAIN = 0.2


@dataclass
class Ticker:
    """A periodic callback on the steady clock, run by spin_until between events."""

    period: float
    callback: Callable[[], None]
    next_due: float = field(default=0.0)

    def __post_init__(self) -> None:
        if not self.period > 0.0:
            raise ValueError(f'a ticker period must be > 0, got {self.period}')
        self.next_due = time.monotonic() + self.period

    def run_if_due(self, now: float) -> None:
        """Run the callback if it is due; keep the phase, skip ticks missed by > a period."""
        if now < self.next_due:
            return
        self.callback()
        self.next_due += self.period
        if self.next_due < now:
            self.next_due = now + self.period


class _Stop:
    requested = ''


def spin_until(
    executor: Executor,
    nodes: Iterable[Node],
    done: Callable[[], bool],
    *,
    timeout: float | None = None,
) -> bool:
    """Spin until done() is true or timeout (s) passes; run the nodes' tickers on the way.

    Returns done(). Every node may carry a `tickers` list of Ticker. This is the loop of
    run_node and of the launch-free tests.
    """
    tickers: list[Ticker] = [t for node in nodes for t in getattr(node, 'tickers', ())]
    deadline = math.inf if timeout is None else time.monotonic() + timeout
    # A ticker's next_due changes only when it runs, so the earliest one is recomputed only
    # after the tickers ran: between events (thousands per second in lockstep) the loop
    # compares one number.
    next_due = -math.inf
    monotonic = time.monotonic
    while not done() and not _Stop.requested:
        now = monotonic()
        if now >= deadline:
            break
        if now >= next_due:
            next_due = math.inf
            for ticker in tickers:
                ticker.run_if_due(now)
                next_due = min(next_due, ticker.next_due)
        wait = min(IDLE_WAKE, next_due - now, deadline - now)
        executor.spin_once(timeout_sec=max(0.0, wait))
    return done()


def _request_stop(signum: int, frame: FrameType | None) -> None:
    _Stop.requested = signal.Signals(signum).name


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None, *,
             linger: float = 0.0) -> int:
    """Create the node, spin it until SIGINT/SIGTERM, shut down in order; return the status.

    With `linger` > 0 the node also stops `linger` seconds after PARENT_GONE arrives, or
    sooner: LINGER_DRAIN seconds after its `quiet()` (if it has one) first returns True.
    """
    rclpy.init(args=list(sys.argv if args is None else args),
               signal_handler_options=SignalHandlerOptions.NO)
    signal.signal(signal.SIGINT, _request_stop)
    signal.signal(signal.SIGTERM, _request_stop)
    stop_at = [float('inf')]
    gone_at = [float('inf')]
    if linger > 0.0:
        def parent_gone(signum: int, frame: FrameType | None) -> None:
            gone_at[0] = min(gone_at[0], time.monotonic())
            stop_at[0] = min(stop_at[0], gone_at[0] + linger)

        signal.signal(PARENT_GONE, parent_gone)
    node: Node | None = None
    status = 0
    try:
        node = factory()
        executor = EventsExecutor()
        executor.add_node(node)
        quiet = getattr(node, 'quiet', None)

        def done() -> bool:
            now = time.monotonic()
            if stop_at[0] > now + LINGER_DRAIN and stop_at[0] < float('inf') \
                    and callable(quiet) and quiet():
                stop_at[0] = now + LINGER_DRAIN  # take what is still queued, then stop
            return not rclpy.ok() or now >= stop_at[0]

        spin_until(executor, [node], done)
        if gone_at[0] < float('inf'):
            node.get_logger().info(f'parent process gone: stopped '
                                   f'{time.monotonic() - gone_at[0]:.2f} s after it')
    except KeyboardInterrupt:
        pass
    except (CoreError, BagError, *ParameterException) as exc:
        print(f'error: {_one_line(exc)}', file=sys.stderr)
        status = 1
    finally:
        if node is not None:
            on_exit = getattr(node, 'on_exit', None)
            if callable(on_exit) and rclpy.ok():
                on_exit()
            node.destroy_node()
        rclpy.try_shutdown()
    return status


def _one_line(exc: BaseException) -> str:
    """Return an exception's message on one line (rclpy's may span several)."""
    return ' '.join(str(exc).split())


@contextlib.contextmanager
def private_context() -> Iterator[Context]:
    """Yield a Context of its own on ROS_DOMAIN_ID, as rclpy's own tests use one."""
    ctx = Context()
    rclpy.init(context=ctx, domain_id=int(os.environ['ROS_DOMAIN_ID']))
    try:
        yield ctx
    finally:
        rclpy.try_shutdown(context=ctx)


class NodeStack:
    """Several nodes on one EventsExecutor in one context, spun by spin_until (in-process)."""

    def __init__(self, ctx: Context, nodes: list[Node]) -> None:
        self.ctx = ctx
        self.nodes = nodes
        self.executor = EventsExecutor(context=ctx)
        for node in nodes:
            self.executor.add_node(node)

    def add(self, node: Node) -> Node:
        """Add a node to the executor; return it."""
        self.nodes.append(node)
        self.executor.add_node(node)
        return node

    def spin_until(self, done: Callable[[], bool], timeout: float) -> bool:
        """Spin until done() or timeout; return done()."""
        return spin_until(self.executor, self.nodes, done, timeout=timeout)

    def spin_for(self, seconds: float) -> None:
        """Spin for `seconds`."""
        spin_until(self.executor, self.nodes, lambda: False, timeout=seconds)

    def close(self) -> None:
        """Destroy every node and shut the executor down."""
        for node in self.nodes:
            node.destroy_node()
        self.executor.shutdown()
