"""alpha' from the measured motion: a filtered derivative of alpha over the odometry stamps.

The paper's law (23) takes alpha' analytically, along the no-slip unicycle (18) at the
commanded v. On a base that does not move like that unicycle (a skid-steer base slides
sideways and its speed lags the command), the real alpha' differs. `alpha_dot: measured`
takes it from the measured alpha = atan2(N, D) itself:

    d_k = wrap(alpha_k - alpha_{k-1}) / h_k,    h_k = t_k - t_{k-1} (the odometry stamps),
    y_k = y_{k-1} + (1 - exp(-h_k / tau)) (d_k - y_{k-1}),

a first-order low-pass (time constant tau) of the finite difference, discretised exactly
for a d held over each interval, so that uneven stamps weigh correctly (a long interval
moves y further). tau = 0 is the plain finite difference. The filter restarts, at the
analytic alpha' of that sample (no spike), at the first sample, after a stamp interval
longer than `max_gap` (lost odometry: the difference over it is stale), at the law's
singular point (alpha undefined), and when the controller says so (new gains or a new
anchor move alpha by a step that is not motion).
"""

from __future__ import annotations

from dataclasses import dataclass
import math

from ..errors import ConfigError
from ..kinematics import wrap_angle
from .cascade import LawOutput

__all__ = ['ALPHA_DOT_MODES', 'AlphaDotConfig', 'MeasuredAlphaRate', 'with_alpha_dot']

ALPHA_DOT_MODES = ('analytic', 'measured')


@dataclass(frozen=True)
class AlphaDotConfig:
    """How the controller takes alpha': 'analytic' (the paper's) or 'measured'.

    time_constant tau (s, >= 0) of the measured derivative's low-pass; max_gap (s, > 0):
    a longer stamp interval restarts the filter.
    """

    mode: str = 'analytic'
    time_constant: float = 0.04
    max_gap: float = 0.1

    def __post_init__(self) -> None:
        if self.mode not in ALPHA_DOT_MODES:
            raise ConfigError(f'alpha_dot must be one of {", ".join(ALPHA_DOT_MODES)}, '
                              f'got {self.mode!r}')
        for name, low_ok in (('time_constant', True), ('max_gap', False)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or \
                    not math.isfinite(value) or value < 0.0 or (value == 0.0 and not low_ok):
                bound = '>= 0' if low_ok else '> 0'
                raise ConfigError(f'alpha_dot_{name} must be finite and {bound}, got {value!r}')


def with_alpha_dot(out: LawOutput, omega_r: float, k_mu: float, alpha_dot: float
                   ) -> LawOutput:
    """Return the law's output with alpha' replaced: omega = omega_r + alpha' - 2 k_mu mu."""
    return out._replace(alpha_dot=alpha_dot, omega=omega_r + alpha_dot - 2.0 * k_mu * out.mu)


class MeasuredAlphaRate:
    """The filtered derivative of alpha over the odometry stamps (see the module)."""

    def __init__(self, config: AlphaDotConfig) -> None:
        self.config = config
        self._max_gap_ns = config.max_gap * 1e9
        self._last: tuple[int, float] | None = None  # (stamp_ns, alpha)
        self.value = 0.0
        self.restarts = 0

    def reset(self) -> None:
        """Forget the past: the next sample restarts the filter."""
        self._last = None

    def update(self, stamp_ns: int, alpha: float, analytic: float, singular: bool = False
               ) -> float:
        """Take alpha at a stamp; return the filtered alpha' (analytic when restarting)."""
        last = self._last
        if singular:
            self._last = None
            self.value = analytic
            return analytic
        self._last = (stamp_ns, alpha)
        if last is None or not 0 < stamp_ns - last[0] <= self._max_gap_ns:
            self.restarts += 1
            self.value = analytic
            return analytic
        h = (stamp_ns - last[0]) * 1e-9
        rate = wrap_angle(alpha - last[1]) / h
        tau = self.config.time_constant
        gain = 1.0 - math.exp(-h / tau) if tau > 0.0 else 1.0
        self.value += gain * (rate - self.value)
        return self.value

    def apply(self, stamp_ns: int, out: LawOutput, omega_r: float, k_mu: float) -> LawOutput:
        """Return the law's output at this odometry stamp with the measured alpha'."""
        rate = self.update(stamp_ns, out.alpha, out.alpha_dot, out.singular)
        return with_alpha_dot(out, omega_r, k_mu, rate)
