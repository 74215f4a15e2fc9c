"""Process orchestration: plan a run, lease its ROS domain, start and follow the node stack.

- `plan`: RunOptions, RunPlan and plan_run (pure data, no side effects);
- `domain`: the per-run ROS domain lease;
- `launch`: finding the executables as `ros2 run` does;
- `watcher`: the run's own rclpy node (graph readiness, activation, progress);
- `execute`: the processes, in order, and run_scenario, used by the CLI and reproduce.
"""

from __future__ import annotations

from .execute import (EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_NODE_FAILED, EXIT_NOT_TRACKED,
                      EXIT_OK, RUN_EXIT_CODES, RunOutcome, execute, print_plan, run_scenario)
from .launch import LauncherError
from .plan import RunError, RunOptions, RunPlan, plan_run

__all__ = [
    'EXIT_BAD_INPUT',
    'EXIT_INTERRUPTED',
    'EXIT_NODE_FAILED',
    'EXIT_NOT_TRACKED',
    'EXIT_OK',
    'RUN_EXIT_CODES',
    'LauncherError',
    'RunError',
    'RunOptions',
    'RunOutcome',
    'RunPlan',
    'execute',
    'plan_run',
    'print_plan',
    'run_scenario',
]
