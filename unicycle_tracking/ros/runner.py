"""Running nodes: the EventsExecutor loop, periodic tickers, and orderly shutdown on signals.

Three facts of this rclpy (7.1, from the Jazzy wheels; pinned by test/test_runner.py) shape
this module:
- `rclpy.experimental.EventsExecutor` is 3-5x faster than SingleThreadedExecutor, but its
  `spin()` does not run timers (at most one tick already due as it starts; and it spins at
  100 % CPU); `spin_once(timeout)` does run them, and waits idle for the timeout when
  nothing is due. So spin_until below is a loop
  of `spin_once(timeout)` on the spinning thread (every rclpy call stays on that thread).
- Periodic work has one mechanism: Tickers on the steady clock, run by that loop between
  events, with the spin_once timeout set to the next tick (no rclpy timers). A due ticker
  runs before events already queued (an rclpy timer would wait its turn behind them), which
  keeps control ticks on time under a burst of messages. A node with periodic work is a
  TickingNode; adding one to an executor that spin_until does not drive (rclpy.spin's, a
  hand-made one) raises TickerError, because nothing would ever tick it.
- rclpy's own signal handlers shut the context down before node code runs, so a node could
  not publish its last message (the controller's zero command). Under run_node, SIGINT and
  SIGTERM only set a flag of that run; the loop sees it within 0.1 s and returns, and the
  node's `on_exit()` runs while the context is still valid. The previous handlers are back
  when run_node returns, and the next run_node starts with a fresh flag.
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
from typing import Any, Callable, Iterable, Iterator, Sequence
import weakref

import rclpy
from rclpy.context import Context
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.executors import Executor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from ..bag.errors import BagError
from ..core.errors import CoreError

__all__ = ['PARENT_GONE', 'NodeStack', 'Ticker', 'TickerError', 'TickingNode', 'private_context',
           'run_node', 'spin_until', 'ticking_executor']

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
    cancelled: bool = field(default=False)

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

    def cancel(self) -> None:
        """Never run again."""
        self.cancelled = True
        self.next_due = math.inf


class _TickerChanges:
    """How many times any TickingNode's tickers were added or removed (spin_until re-reads)."""

    count = 0


class TickerError(RuntimeError):
    """A TickingNode was added to an executor that would never run its tickers."""


# The executors spin_until drives (made by ticking_executor); weak, so they can go away.
_DRIVEN: weakref.WeakSet[Any] = weakref.WeakSet()


def ticking_executor(context: Context | None = None) -> Executor:
    """Return an EventsExecutor for spin_until: the one kind a TickingNode may be added to."""
    executor = EventsExecutor(context=context)
    _DRIVEN.add(executor)
    return executor


class TickingNode(Node):
    """A node with periodic work: `tickers`, run by spin_until (run_node, NodeStack).

    Put it first among the bases (`class Plant(TickingNode)`, `class Controller(TickingNode,
    LifecycleNode)`). Only an executor from ticking_executor() may take the node: any other
    (rclpy.spin's SingleThreadedExecutor, an EventsExecutor made by hand) raises
    TickerError when the node is added, instead of silently never ticking.
    """

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self.tickers: list[Ticker] = []
        super().__init__(*args, **kwargs)

    def add_ticker(self, period: float, callback: Callable[[], None]) -> Ticker:
        """Run callback every period seconds (steady clock) while the node spins; return it."""
        ticker = Ticker(period, callback)
        self.tickers.append(ticker)
        _TickerChanges.count += 1
        return ticker

    def remove_ticker(self, ticker: Ticker) -> None:
        """Cancel a ticker and forget it (the loop no longer even looks at it)."""
        ticker.cancel()
        if ticker in self.tickers:
            self.tickers.remove(ticker)
        _TickerChanges.count += 1

    @property
    def executor(self) -> Executor | None:
        """The executor the node was added to, if any."""
        return Node.executor.fget(self)  # type: ignore[attr-defined,no-any-return]

    @executor.setter
    def executor(self, new_executor: Executor | None) -> None:
        if new_executor is not None and new_executor not in _DRIVEN:
            raise TickerError(
                f'{self.get_name()}: its tickers run only in the loop of ros.runner (run_node, '
                f'NodeStack, spin_until on a ticking_executor()); a '
                f'{type(new_executor).__name__} would never run them')
        Node.executor.fset(self, new_executor)  # type: ignore[attr-defined]


def spin_until(
    executor: Executor,
    nodes: Iterable[Node],
    done: Callable[[], bool],
    *,
    timeout: float | None = None,
) -> bool:
    """Spin until done() is true or timeout (s) passes; run the nodes' tickers on the way.

    Returns done(). The tickers are those of the TickingNodes among `nodes` (re-read after
    add_ticker or remove_ticker, so a ticker added or cancelled meanwhile counts). This is
    the loop of run_node, of NodeStack and of the launch-free tests.
    """
    ticking = [node for node in nodes if isinstance(node, TickingNode)]
    deadline = math.inf if timeout is None else time.monotonic() + timeout
    # A ticker's next_due changes only when it runs (or is cancelled, which only delays it),
    # so the earliest one is recomputed only after the tickers ran or a ticker was added or
    # removed: between events (thousands per second in lockstep) the loop compares two numbers.
    next_due = -math.inf
    seen = -1
    monotonic = time.monotonic
    while not done():
        now = monotonic()
        if now >= deadline:
            break
        if now >= next_due or _TickerChanges.count != seen:
            seen = _TickerChanges.count
            next_due = math.inf
            for node in ticking:
                for ticker in node.tickers:
                    ticker.run_if_due(now)
                    next_due = min(next_due, ticker.next_due)
        wait = min(IDLE_WAKE, next_due - now, deadline - now)
        executor.spin_once(timeout_sec=max(0.0, wait))
    return done()


class _SignalStop:
    """Signal handlers of one run_node: SIGINT/SIGTERM only record the signal's name.

    With `linger` > 0, PARENT_GONE sets the time to stop: `linger` seconds after it arrives.
    """

    def __init__(self, linger: float = 0.0) -> None:
        self.requested = ''
        self.stop_at = math.inf
        self.gone_at = math.inf
        self._linger = linger
        signums = [signal.SIGINT, signal.SIGTERM]
        self._previous = {signum: signal.signal(signum, self._handle) for signum in signums}
        if linger > 0.0:
            self._previous[PARENT_GONE] = signal.signal(PARENT_GONE, self._parent_gone)

    def _handle(self, signum: int, frame: FrameType | None) -> None:
        self.requested = signal.Signals(signum).name

    def _parent_gone(self, signum: int, frame: FrameType | None) -> None:
        self.gone_at = min(self.gone_at, time.monotonic())
        self.stop_at = min(self.stop_at, self.gone_at + self._linger)

    def restore(self) -> None:
        """Put back the handlers that were there before."""
        for signum, handler in self._previous.items():
            signal.signal(signum, handler)


def run_node(factory: Callable[[], Node], args: Sequence[str] | None = None, *,
             linger: float = 0.0) -> int:
    """Create the node, spin it until SIGINT/SIGTERM, shut down in order; return the status.

    With `linger` > 0 the node also stops `linger` seconds after PARENT_GONE arrives, or
    sooner: LINGER_DRAIN seconds after its `quiet()` (if it has one) first returns True.
    """
    rclpy.init(args=list(sys.argv if args is None else args),
               signal_handler_options=SignalHandlerOptions.NO)
    stop = _SignalStop(linger)
    node: Node | None = None
    status = 0
    try:
        node = factory()
        executor = ticking_executor()
        executor.add_node(node)
        quiet = getattr(node, 'quiet', None)

        def done() -> bool:
            now = time.monotonic()
            if stop.stop_at > now + LINGER_DRAIN and stop.stop_at < math.inf \
                    and callable(quiet) and quiet():
                stop.stop_at = now + LINGER_DRAIN  # take what is still queued, then stop
            return bool(stop.requested) or not rclpy.ok() or now >= stop.stop_at

        spin_until(executor, [node], done)
        if stop.gone_at < math.inf:
            node.get_logger().info(f'parent process gone: stopped '
                                   f'{time.monotonic() - stop.gone_at:.2f} s after it')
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
        stop.restore()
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
        self.executor = ticking_executor(ctx)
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
