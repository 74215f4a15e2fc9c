"""What the controller does when the reference ends: stop (default) or hold the final pose.

The trajectory has ended for an odometry stamp when
- it is past the end of the current trajectory (the reference generator announces the end on
  `reference_path`; an empty trajectory ends it at its stamp), or
- in free-running mode, the newest reference sample is older than the odometry by more than
  `reference_timeout` (0.5 s; the generator stopped or died: the manual `ros2 run` wiring
  without an announced end must not leave the robot on its last command). In between (past
  the alignment's 0.1 s extrapolation window) there is no reference and no command, as for a
  late sample: the base holds its last command, as it would for its own command timeout.

Then, decided by `EndConfig` (parameters `end_behavior`, `end_hold_time`, `end_zero_time`):
- `stop`: the very next command is zero (with limits.accel_max or alpha_max set, at the
  end of a trajectory the command ramps down to zero within them; a lost reference stops
  at once). At the end of a trajectory that ends at rest (its last reference speed at most
  controller.REST_FACTOR x trajectory.v_min, 0.075 m/s, as a planner's does, played to its
  end at v_min; not a lost reference, not a
  scenario cut off at speed) whose final heading the robot misses by more than
  `yaw_tolerance` (`end_yaw_tolerance`), it first turns in place towards
  it (`turn_command`: v = 0, omega = -k_mu e_theta) until within half of it, for at most
  `hold_time`: the robot stops where it is, facing the way the trajectory ends, as a
  planner's goal asks (at low speed the cascade law's alpha = atan2(-k_e e_y, v_r) points
  the robot at the path by k_e e_y / v_r, 0.04 rad for 4 mm at v_min). Then zero is
  published on every control step for `zero_time` seconds, after which the controller falls
  silent (the base's own command timeout keeps it stopped);
- `hold`: for `hold_time` seconds the controller regulates the robot to the final reference
  pose with `hold_command`, then stops as `stop` does.
A new trajectory whose reference covers the odometry stamp again resumes tracking.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ..errors import ConfigError
from ..kinematics import wrap_angle

__all__ = ['END_BEHAVIORS', 'EndConfig', 'Phase', 'hold_command', 'turn_command']

END_BEHAVIORS = ('stop', 'hold')


class Phase:
    """The controller's phases around the end of a trajectory."""

    TRACK = 'track'  # following the reference with the cascade law
    HOLD = 'hold'  # past the end: regulating to the final reference pose
    STOP = 'stop'  # past the end: commanding zero
    DONE = 'done'  # the zero hold is over: silent until a new trajectory


@dataclass(frozen=True)
class EndConfig:
    """End behaviour: 'stop' or 'hold', the hold's length and the zero hold's length (s)."""

    behavior: str = 'stop'
    hold_time: float = 2.0
    zero_time: float = 1.0
    yaw_tolerance: float = 0.01

    def __post_init__(self) -> None:
        if self.behavior not in END_BEHAVIORS:
            raise ConfigError(f'end_behavior must be one of {", ".join(END_BEHAVIORS)}, '
                              f'got {self.behavior!r}')
        for name in ('hold_time', 'zero_time', 'yaw_tolerance'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value < 0.0:
                raise ConfigError(f'end_{name} must be finite and >= 0 (s), got {value!r}')


def hold_command(x: float, y: float, theta: float, goal: tuple[float, float, float],
                 k_e: float, k_mu: float) -> tuple[float, float, float, float, float]:
    """Return (v, omega, e_x, e_y, e_theta) that regulate the robot to a fixed goal pose.

    (e_x, e_y, e_theta) is the robot in the goal's frame, as (17). The law is the cascade
    law's limit for v_r = omega_r = 0 without its heading loop towards the position error:
    v = -k_e (e_x cos e_theta + e_y sin e_theta) drives the along-heading distance to the goal
    to zero (forwards or backwards), omega = -k_mu e_theta turns to the goal's heading. It
    removes the along-track and heading errors left at the end; the lateral error stays, since
    a unicycle cannot move sideways without a manoeuvre (no smooth time-invariant feedback
    stabilises a pose: Brockett's condition).
    """
    gx, gy, gtheta = goal
    dx, dy = x - gx, y - gy
    c, s = math.cos(gtheta), math.sin(gtheta)
    e_x, e_y = c * dx + s * dy, -s * dx + c * dy
    e_theta = wrap_angle(theta - gtheta)
    v = -k_e * (e_x * math.cos(e_theta) + e_y * math.sin(e_theta))
    omega = -k_mu * e_theta
    return v, omega, e_x, e_y, e_theta


def turn_command(theta: float, goal_theta: float, k_mu: float) -> tuple[float, float]:
    """Return (e_theta, omega) turning the robot in place to goal_theta (-k_mu e_theta)."""
    e_theta = wrap_angle(theta - goal_theta)
    return e_theta, -k_mu * e_theta
