"""The run's own node: waits for the graph, activates the controller, follows progress.

Named `watch` to keep it apart from core.controller.monitor (the bound monitor of the control law).
Every wait has a steady-clock deadline. One module per concern, each a part of GraphWatcher:

- node: the node, its subscriptions, and the graph's readiness (wait_ready);
- activation: configure and activate the controller (activate_controller);
- odometry: realtime start-up, waiting for odometry and saying why it does not flow;
- cmd_vel: the check of cmd_vel's publishers and subscribers;
- stall: the lockstep watchdog's diagnosis of a stalled step;
- progress: following the run to its end (follow, follow_session).

The decisions (which node stalled a step, why odometry does not arrive) are the pure
functions of core.run_diagnosis; these modules gather what they read from the graph.
"""

from __future__ import annotations

from .progress import stepping_summary
from .watcher import GraphWatcher

__all__ = ['GraphWatcher', 'stepping_summary']
