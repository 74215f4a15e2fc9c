"""The bounds of Sec. 3.2.4: the admissible start region and the run-time conditions.

With P = diag(1/(2 k_e)): rho1 = rho2 = 1/(2 k_e), rho3 = 1, rho4 = 1/k_e, beta = k_e,
q1 = 2 v_r_max, q2 = 2 sqrt(k_e^2 + omega_r_max^2), delta = exp(rho4 q2 |mu0| / (2 rho1 k_mu)).

    s          = v_r_min / sqrt(k_e^2 + omega_r_max^2)                  (51)
    ||e(t0)||  < sqrt(rho1 / rho2) s / delta                            (54)
    |mu(t0)|   < 2 rho1 beta s / (rho4 q1 delta) = k_e s / (q1 delta)   (55)
    |e_theta(t0)| < 2 mu_bound - alpha_max

(55) is implicit in |mu(t0)| through delta; its bound is the unique fixed point
m* = k_e s / (q1 exp(q2 m* / k_mu)), and (54) is evaluated at delta(m*). The paper's printed
mu bounds of Sec. 4.1 and Test 1 follow only with q1 = v_r_max: the "printed" reading,
q1_factor = Q1_PRINTED = 1, the default of compute_bounds, the bound monitor, inspect and
the scenario parameter monitor.q1_factor; the "proof" reading is q1_factor = Q1_PROOF = 2.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
import math

from ..errors import ConfigError
from ..reference.envelope import Envelope
from .cascade import Gains

__all__ = [
    'DEFAULT_Q1_FACTOR',
    'Q1_PRINTED',
    'Q1_PROOF',
    'READINGS',
    'BoundReport',
    'StartCheck',
    'check_start',
    'compute_bounds',
    'd_positive',
    'within_s',
]


# The two readings of q1 in (55), named after what they mean.
Q1_PRINTED = 1.0  # q1 = v_r_max: reproduces the paper's printed mu bounds (4.1, Test 1)
Q1_PROOF = 2.0  # q1 = 2 v_r_max, as the proof derives it
READINGS = {'printed': Q1_PRINTED, 'proof': Q1_PROOF}
DEFAULT_Q1_FACTOR = Q1_PRINTED  # the one default reading (monitor, inspect, scenario)

@dataclass(frozen=True)
class BoundReport:
    """The numbers of Sec. 3.2.4 for one set of gains and one envelope."""

    s: float
    mu0_bound: float
    e0_bound: float
    delta: float
    alpha_max: float
    e_theta0_bound: float
    q1: float
    q2: float
    q1_factor: float

    def as_dict(self) -> dict[str, float]:
        """Return the report as a plain dict (for JSON)."""
        return asdict(self)


@dataclass(frozen=True)
class StartCheck:
    """Whether a start state satisfies (54), (55) and the e_theta(t0) bound."""

    e0_norm: float
    mu0: float
    e_theta0: float
    e0_ok: bool
    mu0_ok: bool
    e_theta0_ok: bool

    @property
    def ok(self) -> bool:
        """Whether every start condition holds."""
        return self.e0_ok and self.mu0_ok and self.e_theta0_ok


def compute_bounds(gains: Gains, envelope: Envelope, *,
                   q1_factor: float = DEFAULT_Q1_FACTOR) -> BoundReport:
    """Compute s (51), the fixed point of (55), (54) there, and the e_theta(t0) bound.

    q1_factor is the factor in q1 = q1_factor * v_r_max: Q1_PROOF (2) as the proof derives
    it, Q1_PRINTED (1, the default) for the reading that reproduces the paper's printed mu
    bounds.

    alpha_max is max |atan2(N, D)| over the admissible box that the paper uses in Sec. 4,
    |e_x|, |e_y| <= e0_bound / sqrt(2) (the square inscribed in the disc (54)), with
    v_r in [v_r_min, v_r_max] and |omega_r| <= omega_r_max. (D, N) is affine in e, in v_r and
    in omega_r separately, and the polar angle is monotonic along a line that misses the
    origin, so the maximum is reached at one of the 4 x 2 x 2 corners; if D <= 0 at a
    corner, the box reaches the jump of arctan(N/D) and alpha_max = pi.
    """
    if not (math.isfinite(q1_factor) and q1_factor > 0.0):
        raise ConfigError(f'q1_factor must be finite and > 0, got {q1_factor}')
    k_e, k_mu = gains.k_e, gains.k_mu
    gain_norm = math.hypot(k_e, envelope.omega_r_max)
    s = envelope.v_r_min / gain_norm
    q1 = q1_factor * envelope.v_r_max
    q2 = 2.0 * gain_norm
    scale = k_e * s / q1
    rate = q2 / k_mu
    mu0_bound = _fixed_point(scale, rate)
    try:
        delta = math.exp(rate * mu0_bound)
    except OverflowError:
        raise ConfigError(
            f'the bounds cannot be computed for k_e = {k_e:g}, k_mu = {k_mu:g} with this '
            f'envelope: delta = exp({rate:.3g} mu0) overflows (gains far outside any '
            'practical range)') from None
    e0_bound = s / delta
    alpha_max = _alpha_max(k_e, envelope, e0_bound / math.sqrt(2.0))
    return BoundReport(
        s=s, mu0_bound=mu0_bound, e0_bound=e0_bound, delta=delta, alpha_max=alpha_max,
        e_theta0_bound=2.0 * mu0_bound - alpha_max, q1=q1, q2=q2, q1_factor=q1_factor)


def _alpha_max(k_e: float, envelope: Envelope, half_width: float) -> float:
    """Return max |atan2(N, D)| over the corners of the box and the envelope."""
    largest = 0.0
    for e_x in (-half_width, half_width):
        for e_y in (-half_width, half_width):
            for v_r in (envelope.v_r_min, envelope.v_r_max):
                for omega_r in (-envelope.omega_r_max, envelope.omega_r_max):
                    d = v_r - k_e * e_x - omega_r * e_y
                    if d <= 0.0:
                        return math.pi
                    largest = max(largest, abs(math.atan2(omega_r * e_x - k_e * e_y, d)))
    return largest


def _fixed_point(scale: float, rate: float) -> float:
    """Solve m = scale * exp(-rate * m) for m > 0 by bisection (the root is unique).

    f(m) = m - scale exp(-rate m) rises strictly from f(0) = -scale < 0 to f(scale) >= 0.
    """
    lo, hi = 0.0, scale
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid - scale * math.exp(-rate * mid) < 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-15 * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


def check_start(
    bounds: BoundReport, e_x: float, e_y: float, e_theta: float, mu0: float
) -> StartCheck:
    """Check a start state against (54), (55) and the e_theta(t0) bound (strict)."""
    e0 = math.hypot(e_x, e_y)
    return StartCheck(
        e0_norm=e0, mu0=mu0, e_theta0=e_theta,
        e0_ok=e0 < bounds.e0_bound,
        mu0_ok=abs(mu0) < bounds.mu0_bound,
        e_theta0_ok=abs(e_theta) < bounds.e_theta0_bound)


def d_positive(d: float) -> bool:
    """Run-time condition behind the guarantee: D(t) > 0 (arctan(N/D) does not jump)."""
    return d > 0.0


def within_s(e_norm: float, s: float) -> bool:
    """Run-time condition (51): ||e(t)|| < s."""
    return e_norm < s
