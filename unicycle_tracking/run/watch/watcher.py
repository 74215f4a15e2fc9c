"""GraphWatcher: the run's own node, with each of its concerns (see the package docstring)."""

from __future__ import annotations

from .activation import Activation
from .odometry import OdometryStartup
from .progress import Progress

__all__ = ['GraphWatcher']


class GraphWatcher(Progress, OdometryStartup, Activation):
    """A small rclpy node of the run itself, on its own context and EventsExecutor."""
