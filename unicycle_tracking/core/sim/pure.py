"""The pure closed-loop simulator: sampled-data (zero-order hold) and continuous time.

Sampled: at t_k = k dt the law sees the exact reference sample and the robot pose, and its
(v, omega) is held over [t_k, t_k+1) while the robot moves on the exact arc. This is what
the lockstep node stack computes, step for step. Continuous: the same law inside the ODE,
integrated by DOP853 at tight tolerances, for checking identities such as mu' = -k_mu mu.

The law is the one the gains belong to (core/law/registry.py): Gains for the cascade law,
KanayamaGains, LinearCascadeGains. The sampled loop optionally applies CommandLimits after
the law, as the controller does (the first command has no previous one to rate-limit from).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
import math
from pathlib import Path

import numpy as np

from ..errors import ConfigError, CoreError
from ..kinematics import integrate_arc
from ..law.cascade import LawOutput, tracking_error
from ..law.registry import LawGains, evaluate_law
from ..limits import CommandLimits
from ..reference.profile import Profile, ReferenceSample

__all__ = [
    'CSV_COLUMNS', 'IntegrationError', 'MAX_EVALUATIONS', 'MAX_STEPS', 'SimResult', 'StartPose',
    'check_step_count', 'control', 'simulate_continuous', 'simulate_sampled', 'step_count',
    'step_time_ns']

# The most samples one simulation keeps (each is a Python row of about half a kB, and a
# sampled step costs about 20 us): a run of 2e6 steps takes under a minute and a GB.
MAX_STEPS = 2_000_000
# The most evaluations of the law the continuous integration may make: DOP853 needs about
# 300 a simulated second on the shipped scenarios; a stiff loop needs millions.
MAX_EVALUATIONS = 500_000


class IntegrationError(CoreError, RuntimeError):
    """The continuous-time integration failed or would not end (a stiff loop)."""

CSV_COLUMNS = (
    't', 'x', 'y', 'theta', 'x_r', 'y_r', 'theta_r', 'v', 'omega', 'v_r', 'omega_r',
    'e_x', 'e_y', 'e_theta', 'mu', 'alpha', 'D')


@dataclass(frozen=True)
class StartPose:
    """The robot's pose at t = 0 in the odom frame (m, m, rad); finite."""

    x: float
    y: float
    theta: float

    def __post_init__(self) -> None:
        for name in ('x', 'y', 'theta'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value):
                raise ConfigError(f'start.{name} must be a finite number, got {value!r}')


@dataclass(frozen=True)
class SimResult:
    """Time series of a closed-loop run, one row per sample t_k (arrays of equal length)."""

    t: np.ndarray
    x: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    x_r: np.ndarray
    y_r: np.ndarray
    theta_r: np.ndarray
    v: np.ndarray
    omega: np.ndarray
    v_r: np.ndarray
    omega_r: np.ndarray
    e_x: np.ndarray
    e_y: np.ndarray
    e_theta: np.ndarray
    mu: np.ndarray
    alpha: np.ndarray
    D: np.ndarray
    N: np.ndarray
    alpha_dot: np.ndarray
    # Per sample: whether a command limit changed the law's (v, omega); empty when unknown.
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=bool))

    @property
    def e_norm(self) -> np.ndarray:
        """Return ||e|| = sqrt(e_x^2 + e_y^2)."""
        norm: np.ndarray = np.hypot(self.e_x, self.e_y)
        return norm

    def write_csv(self, path: str | Path) -> Path:
        """Write CSV_COLUMNS, with theta and theta_r unwrapped; return the path."""
        path = Path(path)
        columns = {name: getattr(self, name) for name in CSV_COLUMNS}
        columns['theta'] = np.unwrap(self.theta)
        columns['theta_r'] = np.unwrap(self.theta_r)
        with path.open('w', newline='', encoding='utf-8') as stream:
            writer = csv.writer(stream)
            writer.writerow(CSV_COLUMNS)
            for row in zip(*(columns[name] for name in CSV_COLUMNS)):
                writer.writerow([repr(float(value)) for value in row])
        return path

    @property
    def saturated_time(self) -> float:
        """Return the time (s) during which a limit was active: dt per limited sample."""
        if len(self.saturated) != len(self.t) or len(self.t) < 2:
            return 0.0
        held = np.diff(self.t)
        return float(np.sum(held[self.saturated[:-1]]))

    @classmethod
    def from_rows(
        cls, rows: list[tuple[float, float, float, float, ReferenceSample, LawOutput]],
        saturated: list[bool] | None = None,
    ) -> SimResult:
        """Build a result from (t, x, y, theta, reference, law output) rows."""
        def col(values: list[float]) -> np.ndarray:
            return np.asarray(values, dtype=float)

        return cls(
            t=col([r[0] for r in rows]), x=col([r[1] for r in rows]),
            y=col([r[2] for r in rows]), theta=col([r[3] for r in rows]),
            x_r=col([r[4].x for r in rows]), y_r=col([r[4].y for r in rows]),
            theta_r=col([r[4].theta for r in rows]), v=col([r[5].v for r in rows]),
            omega=col([r[5].omega for r in rows]), v_r=col([r[4].v for r in rows]),
            omega_r=col([r[4].omega for r in rows]), e_x=col([r[5].e_x for r in rows]),
            e_y=col([r[5].e_y for r in rows]), e_theta=col([r[5].e_theta for r in rows]),
            mu=col([r[5].mu for r in rows]), alpha=col([r[5].alpha for r in rows]),
            D=col([r[5].D for r in rows]), N=col([r[5].N for r in rows]),
            alpha_dot=col([r[5].alpha_dot for r in rows]),
            saturated=np.asarray(saturated if saturated is not None else [False] * len(rows),
                                 dtype=bool))


def step_time_ns(k: int, dt: float) -> int:
    """Return t_k = k dt in integer nanoseconds, the resolution of a ROS stamp.

    Both the simulator and the lockstep plant step on this grid, so that a recorded run
    and the pure simulation see the very same sample times.
    """
    return round(k * dt * 1e9)


def step_count(duration: float, dt: float) -> int:
    """Return the number of whole steps of length dt in duration.

    Rounded down (with a margin for the rounding of duration / dt itself): a run never goes
    past its duration, which for a trajectory file is its end.
    """
    return int(math.floor(duration / dt + 1e-9))


def check_step_count(duration: float, dt: float, what: str = 'dt') -> int:
    """Return step_count(duration, dt); raise ConfigError past MAX_STEPS, with the size."""
    steps = duration / dt
    if steps > MAX_STEPS:
        raise ConfigError(
            f'{what} = {dt:g} s over duration = {duration:g} s is {steps:.3g} steps, more than '
            f'the {MAX_STEPS:.3g} a simulation takes; raise {what} or shorten the duration')
    return step_count(duration, dt)


def control(profile: Profile, gains: LawGains, t: float, x: float, y: float, theta: float
            ) -> tuple[ReferenceSample, LawOutput]:
    """Evaluate the reference at t and the gains' law at the robot pose (x, y, theta)."""
    ref = profile.sample(t)
    e_x, e_y, e_theta = tracking_error(x, y, theta, ref.x, ref.y, ref.theta)
    out = evaluate_law(gains, e_x, e_y, e_theta, ref.v, ref.omega, ref.dv, ref.domega)
    return ref, out


def simulate_sampled(
    profile: Profile, gains: LawGains, start: StartPose, *, dt: float, duration: float,
    limits: CommandLimits | None = None,
) -> SimResult:
    """Run the sampled-data loop: samples at t_k = k dt for k = 0..step_count(duration, dt).

    With limits (and any of them finite), (v, omega) in the result are the limited commands
    that the robot was driven with, and `saturated` marks the samples where a limit acted.
    """
    x, y, theta = start.x, start.y, start.theta
    rows = []
    active = limits if limits is not None and limits.active else None
    saturated: list[bool] = []
    previous: tuple[float, float] | None = None
    n = check_step_count(duration, dt)
    for k in range(n + 1):
        t = step_time_ns(k, dt) * 1e-9
        ref, out = control(profile, gains, t, x, y, theta)
        if active is not None:
            v, omega, hit = active.apply(out.v, out.omega, previous, dt)
            saturated.append(bool(hit))
            previous = (v, omega)
            out = out._replace(v=v, omega=omega)
        if not (math.isfinite(out.v) and math.isfinite(out.omega)):
            raise ConfigError(_diverged(t, out.v, out.omega))
        rows.append((t, x, y, theta, ref, out))
        x, y, theta = integrate_arc(x, y, theta, out.v, out.omega, dt)
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ConfigError(_diverged(t, out.v, out.omega))
    return SimResult.from_rows(rows, saturated if active is not None else None)


def _diverged(t: float, v: float, omega: float) -> str:
    return (f'the closed loop left the floating-point range at t = {t:g} s (v = {v:.3g} m/s, '
            f'omega = {omega:.3g} rad/s): its metrics would be NaN; the gains or the '
            'reference are far outside what a robot can follow')


class _OverBudget(Exception):
    """Raised inside the ODE's right-hand side to stop an integration that would not end."""


def simulate_continuous(
    profile: Profile,
    gains: LawGains,
    start: StartPose,
    *,
    duration: float,
    sample_dt: float = 0.01,
    rtol: float = 1e-12,
    atol: float = 1e-12,
) -> SimResult:
    """Integrate the continuous closed loop with DOP853 and sample it every sample_dt."""
    from scipy.integrate import solve_ivp

    evaluations = [0, 0.0]  # count, latest t

    def rhs(t: float, state: np.ndarray) -> list[float]:
        evaluations[0] += 1
        evaluations[1] = t
        if evaluations[0] > MAX_EVALUATIONS:
            raise _OverBudget
        _, out = control(profile, gains, t, state[0], state[1], state[2])
        return [out.v * math.cos(state[2]), out.v * math.sin(state[2]), out.omega]

    n = check_step_count(duration, sample_dt, 'the sample step dt')
    t_eval = np.arange(n + 1) * sample_dt
    advice = 'the sampled simulation (without --continuous) runs such gains'
    try:
        solution = solve_ivp(
            rhs, (0.0, float(t_eval[-1])), [start.x, start.y, start.theta], method='DOP853',
            t_eval=t_eval, rtol=rtol, atol=atol)
    except _OverBudget:
        raise IntegrationError(
            f'the continuous-time integration needed more than {MAX_EVALUATIONS:.3g} '
            f'evaluations of the law by t = {evaluations[1]:.4g} s of {t_eval[-1]:g} s: the '
            f'loop is too stiff for DOP853 at rtol {rtol:g}; {advice}') from None
    if not solution.success:
        message = ' '.join(str(solution.message).split())
        raise IntegrationError(f'the continuous-time integration failed at t = '
                               f'{evaluations[1]:.4g} s: {message}; {advice}')
    rows = []
    for k, t in enumerate(t_eval):
        x, y, theta = (float(v) for v in solution.y[:, k])
        ref, out = control(profile, gains, float(t), x, y, theta)
        rows.append((float(t), x, y, theta, ref, out))
    return SimResult.from_rows(rows)
