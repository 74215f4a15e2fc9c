"""Shipped scenarios and their pure simulation (no ROS), each loaded or run once a process."""

from __future__ import annotations

from functools import lru_cache

from unicycle_tracking.core.params.scenario import Scenario, load_scenario
from unicycle_tracking.core.sim.pure import SimResult, simulate_sampled

__all__ = ['sampled', 'scenario']


@lru_cache(maxsize=None)
def scenario(name: str, duration: float | None = None) -> Scenario:
    """Return the shipped scenario `name`, its duration replaced if given (shared: read only)."""
    return load_scenario(name) if duration is None else load_scenario(name, duration=duration)


@lru_cache(maxsize=None)
def sampled(name: str, duration: float | None = None) -> SimResult:
    """Return the sampled simulation of scenario `name` (shared: read only)."""
    sc = scenario(name, duration)
    return simulate_sampled(sc.profile, sc.gains, sc.start, dt=sc.dt, duration=sc.duration)
