"""The controller core driving the realistic base, without ROS: a lockstep over odometry stamps.

This is what the node stack computes with `diff_drive_base` when every message arrives at
once: at each odometry stamp t_k (from an OdomSchedule, so uneven and with gaps if asked),
the controller core (TrackingCore, the tracking_controller's decisions) takes the base's
odometry and the exact reference sample at t_k and computes a command; the base holds it,
after an optional latency, until the next stamp. The run's errors are measured on the
ground truth (the base's true pose) against the reference, and on the odometry.

A controller other than TrackingCore (for comparisons) can be given as a callable
(stamp_ns, (x, y, theta), reference sample) -> (v, omega).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable

import numpy as np

from ..controller.tracking import TrackingCore
from ..errors import ConfigError
from ..geometry import yaw_quaternion
from ..law.alpha_dot import AlphaDotConfig
from ..law.cascade import Gains
from ..law.slip import SlipConfig
from ..limits import CommandLimits
from ..reference.profile import Profile, ReferenceSample
from .diffdrive import DiffDriveConfig, DiffDriveModel, OdomSchedule
from .pure import StartPose

__all__ = ['BaseRun', 'Controller', 'core_controller', 'simulate_on_base']

Controller = Callable[[int, tuple[float, float, float], ReferenceSample], tuple[float, float]]


@dataclass(frozen=True)
class BaseRun:
    """One run, a row per odometry stamp: time, true and odometry poses, reference, command."""

    t: np.ndarray
    truth: np.ndarray  # (n, 3): x, y, theta
    odom: np.ndarray  # (n, 3)
    reference: np.ndarray  # (n, 3): x_r, y_r, theta_r
    command: np.ndarray  # (n, 2): v, omega

    def _error(self, pose: np.ndarray) -> np.ndarray:
        dx = pose[:, 0] - self.reference[:, 0]
        dy = pose[:, 1] - self.reference[:, 1]
        c, s = np.cos(self.reference[:, 2]), np.sin(self.reference[:, 2])
        norm: np.ndarray = np.hypot(c * dx + s * dy, -s * dx + c * dy)
        return norm

    @property
    def e_truth(self) -> np.ndarray:
        """Return ||(e_x, e_y)|| of the true pose against the reference."""
        return self._error(self.truth)

    @property
    def e_odom(self) -> np.ndarray:
        """Return ||(e_x, e_y)|| of the odometry against the reference (what the law sees)."""
        return self._error(self.odom)

    def after(self, t0: float, *, odom: bool = False) -> tuple[float, float]:
        """Return (max, mean) of ||e|| over the samples with t >= t0 (ground truth)."""
        e = (self.e_odom if odom else self.e_truth)[self.t >= t0]
        if not e.size:
            raise ConfigError(f'the run has no sample at or after t = {t0:g} s')
        return float(e.max()), float(e.mean())


def core_controller(core: TrackingCore) -> Controller:
    """Return the controller callable of a TrackingCore fed exactly, as in lockstep."""
    def control(stamp_ns: int, pose: tuple[float, float, float], ref: ReferenceSample
                ) -> tuple[float, float]:
        core.accept_reference_pose(stamp_ns, ref.x, ref.y, yaw_quaternion(ref.theta), ref.v,
                                   ref.omega)
        core.accept_reference_accel(stamp_ns, ref.dv, ref.domega)
        core.accept_odometry(stamp_ns, pose[0], pose[1], yaw_quaternion(pose[2]))
        step = core.compute()
        return (0.0, 0.0) if step is None else (step.v, step.omega)

    return control


def simulate_on_base(
    profile: Profile,
    gains: Gains,
    start: StartPose,
    *,
    duration: float,
    config: DiffDriveConfig | None = None,
    schedule: OdomSchedule | None = None,
    alpha_dot: AlphaDotConfig | None = None,
    limits: CommandLimits | None = None,
    omega_scale: float = 1.0,
    slip: SlipConfig | None = None,
    controller: Controller | None = None,
    latency: float = 0.0,
    max_step: float = 0.005,
) -> BaseRun:
    """Run the closed loop on the base for `duration` seconds of odometry stamps.

    Without `controller`, a TrackingCore with these gains, `alpha_dot`, `limits` and
    `omega_scale` (exact alignment, as in lockstep). `latency` (s) delays each command
    after its stamp.
    """
    if not (math.isfinite(latency) and 0.0 <= latency):
        raise ConfigError(f'latency must be finite and >= 0, got {latency!r}')
    schedule = schedule or OdomSchedule()
    if controller is None:
        core = TrackingCore(gains, profile.envelope(duration), limits=limits,
                            exact_alignment=True, alpha_dot=alpha_dot,
                            omega_scale=omega_scale, slip=slip)
        controller = core_controller(core)
    model = DiffDriveModel(config, start.x, start.y, start.theta)
    intervals = schedule.intervals()
    end_ns = round(duration * 1e9)
    stamp_ns = 0
    command = (0.0, 0.0)
    rows: list[tuple[float, ...]] = []
    while stamp_ns <= end_ns:
        ref = profile.sample(stamp_ns * 1e-9)
        pose = model.odom_pose
        new = controller(stamp_ns, pose, ref)
        rows.append((stamp_ns * 1e-9, *model.true_pose, *pose, ref.x, ref.y, ref.theta, *new))
        step_ns = max(1, round(next(intervals) * 1e9))
        delay = min(latency, step_ns * 1e-9)
        if delay > 0.0:
            model.advance(*command, delay, max_step)
        model.advance(*new, step_ns * 1e-9 - delay, max_step)
        command = new
        stamp_ns += step_ns
    table = np.asarray(rows, dtype=float)
    return BaseRun(t=table[:, 0], truth=table[:, 1:4], odom=table[:, 4:7],
                   reference=table[:, 7:10], command=table[:, 10:12])
