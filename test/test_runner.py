"""ros/runner.spin_until's tickers, with a stand-in executor (no ROS traffic)."""

from __future__ import annotations

import time
from typing import Any

import pytest

pytest.importorskip('rclpy')

from unicycle_tracking.ros.runner import Ticker, spin_until  # noqa: E402


class FakeExecutor:
    """Records each spin_once timeout; an 'event' every call, as a busy lockstep loop has."""

    def __init__(self) -> None:
        self.waits: list[float] = []

    def spin_once(self, timeout_sec: float) -> None:
        self.waits.append(timeout_sec)
        time.sleep(min(timeout_sec, 0.0005))


class Holder:
    def __init__(self, tickers: list[Ticker]) -> None:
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
        # ... so there are at most elapsed / period runs; a loaded machine may skip some.
        assert 0.5 * elapsed / period <= len(times) <= elapsed / period + 1e-9, (name, times)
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
