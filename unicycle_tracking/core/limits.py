"""The limits applied to a command after the law: |v|, |omega| and their rates of change."""

from __future__ import annotations

from dataclasses import dataclass
import math

from .errors import ConfigError

__all__ = ['CommandLimits']


@dataclass(frozen=True)
class CommandLimits:
    """Limits applied after the law: |v|, |omega|, |dv/dt|, |domega/dt| (inf = none)."""

    v_max: float = math.inf
    omega_max: float = math.inf
    accel_max: float = math.inf
    alpha_max: float = math.inf

    def __post_init__(self) -> None:
        for name in ('v_max', 'omega_max', 'accel_max', 'alpha_max'):
            value = getattr(self, name)
            if math.isnan(value) or value <= 0.0:
                raise ConfigError(f'limits.{name} must be > 0 (inf for none), got {value}')

    @property
    def active(self) -> bool:
        """Whether any limit is finite."""
        return any(math.isfinite(value) for value in
                   (self.v_max, self.omega_max, self.accel_max, self.alpha_max))

    def apply(self, v: float, omega: float, previous: tuple[float, float] | None, dt: float
              ) -> tuple[float, float, str]:
        """Return (v, omega, which limits bit) for a command dt seconds after `previous`."""
        hit: list[str] = []
        if abs(v) > self.v_max:
            v = math.copysign(self.v_max, v)
            hit.append('v_max')
        if abs(omega) > self.omega_max:
            omega = math.copysign(self.omega_max, omega)
            hit.append('omega_max')
        if previous is not None and dt > 0.0:
            dv_max, dw_max = self.accel_max * dt, self.alpha_max * dt
            if abs(v - previous[0]) > dv_max:
                v = previous[0] + math.copysign(dv_max, v - previous[0])
                hit.append('accel')
            if abs(omega - previous[1]) > dw_max:
                omega = previous[1] + math.copysign(dw_max, omega - previous[1])
                hit.append('angular_accel')
        return v, omega, ','.join(hit)
