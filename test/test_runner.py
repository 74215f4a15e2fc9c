"""ros/runner.py: the rclpy behaviour it is built on, tickers, TickingNode and run_node's signals.

The first tests pin what this rclpy (7.1.6, Jazzy wheels) does, because the runner is shaped
by it: EventsExecutor.spin() does not run timers (at most one tick that was already due),
spin_once(timeout) does and idles for the timeout. If rclpy changes, these fail first and
say which sentence of the runner's docstring is out of date. The ticker schedule of
spin_until is also checked with a stand-in executor (no ROS traffic).
"""

from __future__ import annotations

import json
from pathlib import Path
import subprocess
import sys
import textwrap
import time
from typing import Any

import pytest

rclpy = pytest.importorskip('rclpy')

from rclpy.clock import Clock, ClockType  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.experimental import EventsExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402

from unicycle_tracking.ros.runner import (  # noqa: E402
    NodeStack, Ticker, TickerError, TickingNode, private_context, spin_until)

pytestmark = pytest.mark.ros

ROOT = Path(__file__).resolve().parents[1]


def run_child(code: str, timeout: float = 60.0) -> dict:
    """Run code in a child Python (this test's domain); return the JSON it prints last."""
    proc = subprocess.run([sys.executable, '-c', textwrap.dedent(code)], cwd=ROOT,
                          capture_output=True, text=True, timeout=timeout)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


# --- what this rclpy does ------------------------------------------------------------------

def test_events_executor_spin_does_not_run_timers() -> None:
    # spin() never returns on its own, so a watchdog thread reports and ends the child.
    result = run_child('''
        import json, os, threading, time
        import rclpy
        from rclpy.clock import Clock, ClockType
        from rclpy.context import Context
        from rclpy.experimental import EventsExecutor
        from rclpy.node import Node

        ctx = Context()
        rclpy.init(context=ctx, domain_id=int(os.environ['ROS_DOMAIN_ID']))
        node = Node('spin_probe', context=ctx)
        fired = {'ros': 0, 'steady': 0}
        node.create_timer(0.01, lambda: fired.__setitem__('ros', fired['ros'] + 1))
        node.create_timer(0.01, lambda: fired.__setitem__('steady', fired['steady'] + 1),
                          clock=Clock(clock_type=ClockType.STEADY_TIME))
        executor = EventsExecutor(context=ctx)
        executor.add_node(node)

        def report():
            time.sleep(1.0)
            print(json.dumps(fired), flush=True)
            os._exit(0)

        threading.Thread(target=report, daemon=True).start()
        executor.spin()
    ''')
    # 1 s of 100 Hz timers, about 100 ticks due each: none ran, or (seen on a loaded machine)
    # only one that was due as spin() began. (Should they run, EventsExecutor.spin() runs due
    # timers, and this expectation is to be revised.)
    assert set(result) == {'ros', 'steady'} and all(n <= 1 for n in result.values()), result


def test_events_executor_spin_once_fires_timers_and_idles_for_its_timeout() -> None:
    with private_context() as ctx:
        node = Node('spin_once_probe', context=ctx)
        fired: list[float] = []
        timer = node.create_timer(0.05, lambda: fired.append(time.monotonic()),
                                  clock=Clock(clock_type=ClockType.STEADY_TIME))
        executor = EventsExecutor(context=ctx)
        executor.add_node(node)
        try:
            deadline = time.monotonic() + 30.0
            while len(fired) < 3 and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
            assert len(fired) >= 3  # spin_once does run timers
            node.destroy_timer(timer)
            # Nothing due: each call waits out its timeout instead of returning at once.
            # (The upper side is loose: a loaded machine may deschedule us.)
            wall, cpu = time.monotonic(), time.process_time()
            for _ in range(5):
                executor.spin_once(timeout_sec=0.05)
            wall, cpu = time.monotonic() - wall, time.process_time() - cpu
            assert 5 * 0.05 * 0.9 <= wall < 5.0
            assert cpu < 0.5 * wall  # idle, not a busy loop
        finally:
            node.destroy_node()
            executor.shutdown()


# --- tickers ------------------------------------------------------------------------------

def test_ticker_keeps_its_phase_and_skips_what_it_missed() -> None:
    calls: list[int] = []
    ticker = Ticker(0.1, lambda: calls.append(1))
    t0 = ticker.next_due
    ticker.run_if_due(t0 - 0.01)
    assert calls == []
    ticker.run_if_due(t0 + 0.03)  # late by 30 ms: runs, and the next one stays on the grid
    assert calls == [1] and ticker.next_due == pytest.approx(t0 + 0.1)
    ticker.run_if_due(t0 + 0.55)  # four periods missed: one run, then the next after now
    assert calls == [1, 1] and ticker.next_due == pytest.approx(t0 + 0.65)
    ticker.cancel()
    ticker.run_if_due(t0 + 100.0)
    assert calls == [1, 1]
    with pytest.raises(ValueError, match='period must be > 0'):
        Ticker(0.0, lambda: None)


def test_ticking_node_ticks_in_the_runner_loop() -> None:
    with private_context() as ctx:
        node = TickingNode('ticking', context=ctx)
        ticks: list[float] = []
        node.add_ticker(0.01, lambda: ticks.append(time.monotonic()))
        late = node.add_ticker(0.01, lambda: None)
        stack = NodeStack(ctx, [node])
        try:
            assert stack.spin_until(lambda: len(ticks) >= 5, timeout=30.0)
            # A ticker added while spinning runs too; a cancelled one never again.
            added: list[int] = []
            node.add_ticker(0.01, lambda: added.append(1))
            node.remove_ticker(late)
            assert late.cancelled and late not in node.tickers
            assert stack.spin_until(lambda: len(added) >= 3, timeout=30.0)
        finally:
            stack.close()


def test_ticking_node_refuses_an_executor_that_would_never_tick_it() -> None:
    with private_context() as ctx:
        node = TickingNode('not_ticked', context=ctx)
        node.add_ticker(0.01, lambda: None)
        try:
            # rclpy.spin(node) adds the node to a SingleThreadedExecutor first: it fails here,
            # loudly, instead of spinning a node whose periodic work never runs.
            with pytest.raises(TickerError, match='not_ticked: its tickers run only'):
                rclpy.spin(node, executor=SingleThreadedExecutor(context=ctx))
            with pytest.raises(TickerError, match='EventsExecutor would never run them'):
                EventsExecutor(context=ctx).add_node(node)
            plain = Node('plain', context=ctx)  # a plain node may go anywhere
            executor = EventsExecutor(context=ctx)
            executor.add_node(plain)
            assert spin_until(executor, [plain], lambda: True, timeout=1.0)
            plain.destroy_node()
        finally:
            node.destroy_node()


class FakeExecutor:
    """Records each spin_once timeout; an 'event' every call, as a busy lockstep loop has."""

    def __init__(self) -> None:
        self.waits: list[float] = []

    def spin_once(self, timeout_sec: float) -> None:
        self.waits.append(timeout_sec)
        time.sleep(min(timeout_sec, 0.0005))


class Holder(TickingNode):
    """A stand-in TickingNode for spin_until: its tickers, and no ROS node under it."""

    def __init__(self, tickers: list[Ticker]) -> None:  # no Node.__init__: no context needed
        self.tickers = tickers


def test_tickers_run_on_schedule_never_early_and_waits_never_pass_the_next_tick() -> None:
    runs: dict[str, list[float]] = {'a': [], 'b': []}
    a = Ticker(0.01, lambda: runs['a'].append(time.monotonic()))
    b = Ticker(0.025, lambda: runs['b'].append(time.monotonic()))
    created = {'a': a.next_due - a.period, 'b': b.next_due - b.period}
    executor = FakeExecutor()
    nodes: list[Any] = [Holder([a]), Holder([b]), Holder([])]
    start = time.monotonic()
    assert not spin_until(executor, nodes, lambda: False, timeout=0.3)  # type: ignore[arg-type]
    elapsed = time.monotonic() - start
    assert 0.3 <= elapsed < 0.3 + 0.2
    for name, period in (('a', 0.01), ('b', 0.025)):
        times = runs[name]
        # The k-th run is never before its due time (creation + (k + 1) periods) ...
        for k, t in enumerate(times):
            assert t >= created[name] + (k + 1) * period - 1e-6, (name, k)
        # ... so there are at most elapsed / period runs. A stall (20-150 ms here) skips
        # the ticks it swallows, so the lower bound only says the ticker kept running.
        assert 2 <= len(times) <= elapsed / period + 1e-9, (name, times)
    # No wait passes the earliest next tick (the shorter period) or the deadline.
    assert executor.waits and max(executor.waits) <= 0.01 + 1e-9
    assert min(executor.waits) >= 0.0


def test_done_stops_at_once_and_no_tickers_wait_at_most_the_idle_wake() -> None:
    executor = FakeExecutor()
    calls = iter(range(10**6))
    assert spin_until(executor, [Holder([])], lambda: next(calls) >= 5,  # type: ignore[arg-type]
                      timeout=5.0)
    assert len(executor.waits) == 5
    assert all(0.0 <= w <= 0.1 for w in executor.waits)


# --- run_node -----------------------------------------------------------------------------

def test_two_nodes_run_in_turn_both_run_and_stop_on_their_own_signal() -> None:
    # Each node ticks five times, then sends this process SIGINT: run_node returns 0. The
    # second run must not see the first run's signal (it once did: a process-global flag).
    result = run_child('''
        import json, os, signal
        from unicycle_tracking.ros.runner import TickingNode, run_node

        runs = []

        def factory(name):
            def make():
                node = TickingNode(name)
                ticks = []

                def tick():
                    ticks.append(1)
                    if len(ticks) == 5:
                        os.kill(os.getpid(), signal.SIGINT)

                node.add_ticker(0.02, tick)
                node.on_exit = lambda: runs.append([name, len(ticks)])
                return node
            return make

        # What the handlers were (a process started in the background by a shell without job
        # control begins with SIGINT ignored, and Python then installs no handler of its own).
        before = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM))
        statuses = [run_node(factory('first'), ['first']),
                    run_node(factory('second'), ['second'])]
        restored = (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == before
        print(json.dumps({'statuses': statuses, 'runs': runs, 'restored': restored}))
    ''')
    assert result == {'statuses': [0, 0], 'runs': [['first', 5], ['second', 5]],
                      'restored': True}

