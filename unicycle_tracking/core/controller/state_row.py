"""The row the controller publishes on tracking/state, in the order of STATE_FIELDS.

STATE_FIELDS is in core.controller.state_layout.

One row per tracked step: the stamp of the odometry it answers (s), the errors and the law's
internals, the command, ||e||, the margins to the bounds (BoundMonitor.margins: NaN for a
law they do not cover, as mu, alpha and D are then), the level last published (0 before
any), whether the command was limited, and how many input messages were dropped so far.
"""

from __future__ import annotations

import math

from .monitor import BoundMonitor
from .tracking import ControlStep

__all__ = ['state_row']


def state_row(odom_stamp_ns: int, step: ControlStep, monitor: BoundMonitor, level: int,
              dropped: int) -> tuple[float, ...]:
    """Return the tracking/state values of `step`, answering odometry stamped odom_stamp_ns."""
    law = step.law
    e_norm = math.hypot(law.e_x, law.e_y)
    s_margin, mu_margin = monitor.margins(e_norm, law.mu)
    return (odom_stamp_ns * 1e-9, law.e_x, law.e_y, law.e_theta, law.mu, law.alpha, law.D,
            law.N, step.v, step.omega, law.alpha_dot, e_norm, s_margin, mu_margin,
            float(max(level, 0)), 1.0 if step.saturated else 0.0, float(dropped))
