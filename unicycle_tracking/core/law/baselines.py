"""Two baseline tracking laws, for comparison with the cascade law (docs/laws.md).

Both are written in the robot-frame errors of Kanayama et al. (1990), the reference seen from
the robot:

    x_e =  cos theta (x_r - x) + sin theta (y_r - y)
    y_e = -sin theta (x_r - x) + cos theta (y_r - y)
    theta_e = wrap(theta_r - theta)

which relate to the paper's errors (17) by (x_e, y_e) = -R(-e_theta) (e_x, e_y) and
theta_e = -e_theta. Each law keeps its own convention inside; the conversion happens only at
the boundary (robot_frame_error), so that every law has cascade_law's call signature:
(e_x, e_y, e_theta, v_r, omega_r, v_r', omega_r', *gains) -> LawOutput. The fields of LawOutput
that only the cascade law defines (mu, alpha, alpha', D, N) are NaN.

- Kanayama, Kimura, Miyazaki, Noguchi (1990):
      v = v_r cos theta_e + k_x x_e,  omega = omega_r + v_r (k_y y_e + k_theta sin theta_e),
  with k_x, k_y, k_theta > 0.
- Panteley, Lefeber, Loria, Nijmeijer (1998), the linear cascaded law:
      omega = omega_r + c1 theta_e,  v = v_r + c2 x_e - c3 omega_r y_e,
  with c1 > 0, c2 > 0, c3 > -1; exponentially stable only if omega_r is persistently
  exciting: on a straight line y_e does not converge.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import ClassVar

from ..errors import ConfigError
from ..kinematics import wrap_angle
from .cascade import LawOutput

__all__ = [
    'KanayamaGains',
    'LinearCascadeGains',
    'kanayama_law',
    'linear_cascade_law',
    'robot_frame_error',
]

_NAN = math.nan


def _number(law: str, name: str, value: object) -> float:
    """Return value as a float, or raise ConfigError naming the law and the gain."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{law}: gain {name} must be a number, got {value!r}')
    if not math.isfinite(value):
        raise ConfigError(f'{law}: gain {name} must be finite, got {value!r}')
    return float(value)


@dataclass(frozen=True)
class KanayamaGains:
    """Gains of Kanayama et al. (1990): k_x (1/s), k_y (1/m^2), k_theta (1/m); all > 0."""

    law: ClassVar[str] = 'kanayama'
    names: ClassVar[tuple[str, ...]] = ('k_x', 'k_y', 'k_theta')

    k_x: float
    k_y: float
    k_theta: float

    def __post_init__(self) -> None:
        for name in self.names:
            if _number(self.law, name, getattr(self, name)) <= 0.0:
                raise ConfigError(f'{self.law}: gain {name} must be > 0, got '
                                  f'{getattr(self, name)!r}')

    def values(self) -> tuple[float, ...]:
        """Return the gains in the order of names (the law's trailing arguments)."""
        return (self.k_x, self.k_y, self.k_theta)


@dataclass(frozen=True)
class LinearCascadeGains:
    """Gains of the linear cascaded law of Panteley et al. (1998): c1 > 0, c2 > 0, c3 > -1."""

    law: ClassVar[str] = 'linear_cascade'
    names: ClassVar[tuple[str, ...]] = ('c1', 'c2', 'c3')

    c1: float
    c2: float
    c3: float

    def __post_init__(self) -> None:
        for name, low in (('c1', 0.0), ('c2', 0.0), ('c3', -1.0)):
            if _number(self.law, name, getattr(self, name)) <= low:
                raise ConfigError(f'{self.law}: gain {name} must be > {low:g}, got '
                                  f'{getattr(self, name)!r}')

    def values(self) -> tuple[float, ...]:
        """Return the gains in the order of names (the law's trailing arguments)."""
        return (self.c1, self.c2, self.c3)


def robot_frame_error(e_x: float, e_y: float, e_theta: float) -> tuple[float, float, float]:
    """Convert the paper's errors (17) to Kanayama's: (x_e, y_e) = -R(-e_theta) e, -e_theta."""
    c = math.cos(e_theta)
    s = math.sin(e_theta)
    return -(c * e_x + s * e_y), -(c * e_y - s * e_x), wrap_angle(-e_theta)


def _output(v: float, omega: float, e_x: float, e_y: float, e_theta: float) -> LawOutput:
    return LawOutput(v, omega, e_x, e_y, e_theta, _NAN, _NAN, _NAN, _NAN, _NAN, False)


def kanayama_law(
    e_x: float,
    e_y: float,
    e_theta: float,
    v_r: float,
    omega_r: float,
    dv_r: float,
    domega_r: float,
    k_x: float,
    k_y: float,
    k_theta: float,
) -> LawOutput:
    """Evaluate Kanayama's law at the paper's errors; v_r', omega_r' are not used.

    v = v_r cos theta_e + k_x x_e,  omega = omega_r + v_r (k_y y_e + k_theta sin theta_e).
    """
    x_e, y_e, theta_e = robot_frame_error(e_x, e_y, e_theta)
    v = v_r * math.cos(theta_e) + k_x * x_e
    omega = omega_r + v_r * (k_y * y_e + k_theta * math.sin(theta_e))
    return _output(v, omega, e_x, e_y, e_theta)


def linear_cascade_law(
    e_x: float,
    e_y: float,
    e_theta: float,
    v_r: float,
    omega_r: float,
    dv_r: float,
    domega_r: float,
    c1: float,
    c2: float,
    c3: float,
) -> LawOutput:
    """Evaluate the linear cascaded law at the paper's errors; v_r', omega_r' are not used.

    omega = omega_r + c1 theta_e,  v = v_r + c2 x_e - c3 omega_r y_e.
    """
    x_e, y_e, theta_e = robot_frame_error(e_x, e_y, e_theta)
    omega = omega_r + c1 * theta_e
    v = v_r + c2 * x_e - c3 * omega_r * y_e
    return _output(v, omega, e_x, e_y, e_theta)
