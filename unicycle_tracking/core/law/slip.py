"""Skid-steer slip compensation: the base's centre of rotation, estimated and planned for.

A skid-steer base does not meet the unicycle's no-slip constraint. In the kinematic model of
Martínez et al. (2005, "Approximating kinematics for tracked mobile robots", IJRR 24(10))
and Mandow et al. (2007, "Experimental kinematics for wheeled skid-steer mobile robots",
IROS), the body turns about an instantaneous centre of rotation (ICR) whose longitudinal
coordinate x_icr (in base_link, forward positive) is a property of the base and the ground,
nearly constant for a given terrain. base_link then has a lateral velocity

    v_y = -x_icr omega                                                          (S1)

(for x_icr > 0 it slides out of the turn). Two pieces, both pure:

1. `IcrEstimator`: x_icr by exponentially weighted, regularised least squares on (S1) from
   the odometry poses. Over a stamp interval h the pose moves by (dx, dy) and turns by
   dtheta; the body-frame lateral velocity v_y is the chord's component normal to the mid
   heading, divided by h sinc(dtheta / 2) (exact for a constant twist), and
   omega = dtheta / h. The measured omega carries the odometry's noise (1 mrad at 50 Hz is
   0.07 rad/s), which would bias plain least squares towards 0 (errors in the regressor),
   so the reference's omega_r at that stamp is the instrument z (instrumental variables:
   correlated with omega, not with the odometry's noise). With the weights
   w_i = e^(-(t_now - t_i) / T) h_i,

       x_icr = -sum(w v_y z) / (max(sum(w omega z), 0) + S0),

   S0 = PRIOR_WEIGHT a prior of x_icr = 0 (no slip) worth a second of 0.05 rad/s turning.
   Both v_y and omega are measured motion; the command does not enter, so nothing winds up
   when the base saturates, lags or stops (a base that does not move adds nothing to either
   sum, and the forgetting alone only relaxes the estimate towards the prior). The estimate
   is clamped to |x_icr| <= icr_max. A stamp interval longer than MAX_INTERVAL_NS restarts
   the difference; one whose v_y or omega no base of the bound could have (LATERAL_MARGIN,
   MAX_YAW_RATE) is a jump of the pose and is skipped.
2. `slip_law`: the cascade law (19)-(23) for a base with the lateral velocity v_y of (S1).
   The law asks for the robot's velocity in the reference frame to be (D, N), which makes
   e' = -k_e e; the base's velocity there is R(e_theta) (v, v_y). At e_theta = alpha the two
   agree when R(alpha) (v, v_y) = (D, N), that is

       v = sqrt(D^2 + N^2 - v_y^2),   alpha = atan2(N, D) - atan2(v_y, v),       (S2)

   the heading turned from the wanted direction by the side-slip angle beta = atan2(v_y, v).
   mu = wrap(e_theta - alpha) / 2 and omega = omega_r + alpha' - 2 k_mu mu as in (23).
   The controller takes v_y = -x_icr omega_r: the yaw rate the base has while it tracks,
   a feed-forward that closes no loop through the measured or the commanded omega.
   alpha' is analytic along the slipping unicycle (18) plus R(e_theta) (0, v_y), with v_y
   and beta held (slowly varying); `alpha_dot: measured` differentiates this alpha instead.
   With v_y = 0 this is the paper's law. |v_y| is bounded by MAX_SLIP_RATIO ||(D, N)||
   (|beta| <= 30 degrees), so that v stays away from zero.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ..errors import ConfigError
from ..kinematics import wrap_angle
from .cascade import V_SINGULAR, LawOutput

__all__ = ['SLIP_MODES', 'IcrEstimator', 'SlipConfig', 'slip_law']

SLIP_MODES = ('none', 'icr')
PRIOR_WEIGHT = 0.05 ** 2 * 1.0  # rad^2/s^2 x s: a second of 0.05 rad/s turning
MAX_INTERVAL_NS = 500_000_000  # a longer odometry interval restarts the difference
MAX_SLIP_RATIO = 0.5  # |v_y| <= this x ||(D, N)||: |beta| <= 30 degrees
# An interval whose lateral speed exceeds icr_max |omega| by more than this (m/s), or whose
# yaw rate exceeds MAX_YAW_RATE (rad/s), is a jump of the pose (a localiser's correction),
# not motion: it is skipped. 1 mm of odometry noise at 50 Hz is 0.07 m/s of v_y.
LATERAL_MARGIN = 0.5
MAX_YAW_RATE = 10.0


@dataclass(frozen=True)
class SlipConfig:
    """Slip compensation: 'none' (the paper's law) or 'icr' (S1)-(S2).

    window T (s, > 0): the time constant of the estimator's forgetting; icr_max (m, > 0):
    the bound on |x_icr|.
    """

    mode: str = 'none'
    window: float = 5.0
    icr_max: float = 0.5

    def __post_init__(self) -> None:
        if self.mode not in SLIP_MODES:
            raise ConfigError(f'slip_compensation must be one of {", ".join(SLIP_MODES)}, '
                              f'got {self.mode!r}')
        for name in ('window', 'icr_max'):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or value <= 0.0:
                raise ConfigError(f'slip_{name} must be finite and > 0, got {value!r}')


class IcrEstimator:
    """x_icr of (S1) from successive odometry poses (see the module)."""

    def __init__(self, config: SlipConfig) -> None:
        self.config = config
        self.reset()

    def reset(self) -> None:
        """Forget everything: the estimate returns to the prior, x_icr = 0."""
        self._last: tuple[int, float, float, float] | None = None
        self._sum_vw = 0.0  # sum of w v_y z
        self._sum_ww = 0.0  # sum of w omega z
        self.omega = 0.0  # the latest measured yaw rate (rad/s)
        self.v_lateral = 0.0  # the latest measured lateral velocity (m/s)
        self.jumps = 0  # intervals skipped as jumps of the pose

    @property
    def icr(self) -> float:
        """Return the estimate of x_icr (m), clamped to +-icr_max."""
        value = -self._sum_vw / (max(self._sum_ww, 0.0) + PRIOR_WEIGHT)
        bound = self.config.icr_max
        return min(max(value, -bound), bound)

    def lateral_velocity(self, omega: float) -> float:
        """Return v_y of (S1) at the yaw rate omega with the current estimate."""
        return -self.icr * omega

    def update(self, stamp_ns: int, x: float, y: float, theta: float, instrument: float
               ) -> None:
        """Take an odometry pose and the instrument z (the reference's omega_r) there."""
        last = self._last
        self._last = (stamp_ns, x, y, theta)
        if last is None or not 0 < stamp_ns - last[0] <= MAX_INTERVAL_NS:
            return
        h = (stamp_ns - last[0]) * 1e-9
        turn = wrap_angle(theta - last[3])
        mid = last[3] + 0.5 * turn
        half = 0.5 * turn
        sinc = math.sin(half) / half if half else 1.0
        chord = -math.sin(mid) * (x - last[1]) + math.cos(mid) * (y - last[2])
        v_lateral, omega = chord / (h * sinc), turn / h
        if abs(omega) > MAX_YAW_RATE or \
                abs(v_lateral) > self.config.icr_max * abs(omega) + LATERAL_MARGIN:
            self.jumps += 1
            return
        self.v_lateral, self.omega = v_lateral, omega
        forget = math.exp(-h / self.config.window)
        self._sum_vw = forget * self._sum_vw + h * self.v_lateral * instrument
        self._sum_ww = forget * self._sum_ww + h * self.omega * instrument


def slip_law(
    e_x: float,
    e_y: float,
    e_theta: float,
    v_r: float,
    omega_r: float,
    dv_r: float,
    domega_r: float,
    k_e: float,
    k_mu: float,
    v_lateral: float,
) -> LawOutput:
    """Evaluate the cascade law for a base with lateral velocity v_lateral, (S2).

    The output's alpha is the heading to hold (atan2(N, D) - beta); D and N are the
    paper's. With v_lateral = 0 it equals cascade_law.
    """
    d = v_r - k_e * e_x - omega_r * e_y
    n = omega_r * e_x - k_e * e_y
    wanted = math.hypot(d, n)
    bound = MAX_SLIP_RATIO * wanted
    v_y = min(max(v_lateral, -bound), bound)
    v = math.sqrt(max(wanted * wanted - v_y * v_y, 0.0))
    alpha = math.atan2(n, d) - math.atan2(v_y, v)
    mu = 0.5 * wrap_angle(e_theta - alpha)
    singular = wanted < V_SINGULAR
    if singular:
        alpha_dot = 0.0
    else:
        c, s = math.cos(e_theta), math.sin(e_theta)
        ex_dot = -v_r + omega_r * e_y + v * c - v_y * s
        ey_dot = -omega_r * e_x + v * s + v_y * c
        n_dot = domega_r * e_x + omega_r * ex_dot - k_e * ey_dot
        d_dot = dv_r - k_e * ex_dot - domega_r * e_y - omega_r * ey_dot
        alpha_dot = ((n_dot * (d / wanted)) - (n * (d_dot / wanted))) / wanted
    omega = omega_r + alpha_dot - 2.0 * k_mu * mu
    return LawOutput(v, omega, e_x, e_y, e_theta, mu, alpha, alpha_dot, d, n, singular)
