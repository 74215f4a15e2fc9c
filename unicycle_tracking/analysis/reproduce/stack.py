"""The reproduction's runs through the node stack: lockstep, recorded, one log file each."""

from __future__ import annotations

import io
from pathlib import Path
import time
from typing import IO, Any, Callable

from ...core.params.scenario import load_scenario, resolve_scenario_path
from .result import ReproduceError

__all__ = ['record_scenario', 'run_all', 'run_logged']


def record_scenario(name: str, bags_dir: Path, *, duration: float | None = None,
                    out: IO[str] | None = None) -> Path:
    """Run the shipped scenario `name` through the node stack in lockstep; return its bag.

    run.run_scenario makes the run; this names the bag after the scenario, shortens the run
    to `duration` when given, and raises ReproduceError when the run fails. The run leases a
    ROS domain of its own; the orchestrator's output goes to `out`. Must be called from the
    main thread (execute() handles signals).
    """
    from ...run import EXIT_INTERRUPTED, LauncherError, RunError, RunOptions, run_scenario

    path = resolve_scenario_path(name)
    overrides: dict[str, Any] = {} if duration is None else {'duration': float(duration)}
    scenario = load_scenario(path, **overrides)
    options = RunOptions(scenario_path=path, scenario_name=scenario.name, overrides=overrides,
                         bag_dir=bags_dir, bag_name=name)
    try:
        outcome = run_scenario(options, scenario, out=out or io.StringIO())
    except (LauncherError, RunError) as exc:
        raise ReproduceError(f'{name}: {exc}') from None
    plan, status = outcome.plan, outcome.status
    if status == EXIT_INTERRUPTED:
        raise KeyboardInterrupt
    if status != 0 or plan.bag_path is None:
        raise ReproduceError(f'{name}: the run failed (status {status}); node logs in '
                             f'{plan.log_dir}')
    return plan.bag_path


def run_logged(name: str, bags_dir: Path, duration: float | None,
               log_path: Path) -> tuple[Path, float]:
    """Run a scenario with its output in log_path; return (bag, wall seconds)."""
    started = time.monotonic()
    with log_path.open('w', encoding='utf-8') as stream:
        bag = record_scenario(name, bags_dir, duration=duration, out=stream)
    return bag, time.monotonic() - started


def run_all(names: list[str], bags_dir: Path, durations: dict[str, float | None],
            logs: Path, jobs: int, say: Callable[[str], None]) -> dict[str, tuple[Path, float]]:
    """Run the scenarios, `jobs` at a time (each in a process of its own when jobs > 1)."""
    runs: dict[str, tuple[Path, float]] = {}
    if jobs <= 1:
        for name in names:
            say(f'{name}: running through the node stack (lockstep)')
            runs[name] = run_logged(name, bags_dir, durations[name], logs / f'{name}.txt')
            say(f'  {name}: done in {runs[name][1]:.1f} s wall')
        return runs
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    say(f"running {', '.join(names)} through the node stack (lockstep), {jobs} at a time")
    context = multiprocessing.get_context('spawn')  # no fork of a process that has DDS threads
    with ProcessPoolExecutor(max_workers=jobs, mp_context=context) as pool:
        futures = {name: pool.submit(run_logged, name, bags_dir, durations[name],
                                     logs / f'{name}.txt') for name in names}
        for name, future in futures.items():
            runs[name] = future.result()
            say(f'  {name}: done in {runs[name][1]:.1f} s wall')
    return runs

