"""The tracking laws by name: the cascade law and the two baselines, behind one signature.

Every law is `function(e_x, e_y, e_theta, v_r, omega_r, v_r', omega_r', *gains.values())`
-> LawOutput, with the paper's errors (17) in and (v, omega) out; a law in another error
convention converts at its own boundary (core/law/baselines.py). Each law's gains are a frozen
dataclass that validates itself and names its law (`gains.law`), so a gains object alone
selects the law: evaluate_law(gains, ...) cannot pair one law with another law's gains.

matched_gains picks the baselines' gains from the cascade's (docs/laws.md, "Matched
gains"): each baseline gets the slowest linearised rate k_e of the cascade law.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Callable, Mapping, Sequence, Union

from ..errors import ConfigError
from ..paramfile import ros_scalar
from ..reference.envelope import Envelope
from .baselines import KanayamaGains, LinearCascadeGains, kanayama_law, linear_cascade_law
from .cascade import Gains, LawOutput, cascade_law

__all__ = [
    'LAWS',
    'LAW_NAMES',
    'LawGains',
    'LawSpec',
    'evaluate_law',
    'law_spec',
    'make_gains',
    'matched_gains',
    'override_gains',
    'parse_gain_overrides',
]

LawGains = Union[Gains, KanayamaGains, LinearCascadeGains]
LawFunction = Callable[..., LawOutput]


@dataclass(frozen=True)
class LawSpec:
    """A law in the registry: its name, its gains' type and its function."""

    name: str
    title: str
    gains_type: type[LawGains]
    function: LawFunction
    conditions: str

    @property
    def gain_names(self) -> tuple[str, ...]:
        """Return the names of the gains, in the function's argument order."""
        names: tuple[str, ...] = self.gains_type.names
        return names


LAWS: dict[str, LawSpec] = {
    'cascade': LawSpec(
        'cascade', 'Petrov & Kralov (2025), cascade law (19)-(23)', Gains, cascade_law,
        'k_e > 0, k_mu > 0 (the proof asks k_mu > k_e / 2)'),
    'kanayama': LawSpec(
        'kanayama', 'Kanayama et al. (1990)', KanayamaGains, kanayama_law,
        'k_x > 0, k_y > 0, k_theta > 0'),
    'linear_cascade': LawSpec(
        'linear_cascade', 'Panteley et al. (1998), linear cascaded law', LinearCascadeGains,
        linear_cascade_law, 'c1 > 0, c2 > 0, c3 > -1'),
}
LAW_NAMES = tuple(LAWS)


def law_spec(name: str) -> LawSpec:
    """Return the registered law called name, or raise ConfigError listing the choices."""
    spec = LAWS.get(name)
    if spec is None:
        raise ConfigError(f'unknown law {name!r}: use one of {", ".join(LAW_NAMES)}')
    return spec


def make_gains(name: str, values: Mapping[str, float]) -> LawGains:
    """Build the gains of law `name` from {gain name: value}; every gain is required."""
    spec = law_spec(name)
    unknown = sorted(set(values) - set(spec.gain_names))
    if unknown:
        raise ConfigError(f'{name}: unknown gain {unknown[0]!r}; its gains are '
                          f'{", ".join(spec.gain_names)}')
    missing = [gain for gain in spec.gain_names if gain not in values]
    if missing:
        raise ConfigError(f'{name}: gain {missing[0]} is missing')
    return spec.gains_type(**{gain: values[gain] for gain in spec.gain_names})


def evaluate_law(
    gains: LawGains, e_x: float, e_y: float, e_theta: float, v_r: float, omega_r: float,
    dv_r: float, domega_r: float,
) -> LawOutput:
    """Evaluate the law that `gains` belongs to at the paper's errors (17)."""
    return LAWS[gains.law].function(e_x, e_y, e_theta, v_r, omega_r, dv_r, domega_r,
                                    *gains.values())


def matched_gains(cascade: Gains, envelope: Envelope) -> dict[str, LawGains]:
    """Return each law's gains matched to the cascade's k_e (docs/laws.md, "Matched gains").

    - kanayama: linearised about a straight reference at v_r,max its x_e decays at k_x and
      (y_e, theta_e) obey s^2 + v_r k_theta s + v_r^2 k_y = 0; a double pole at -k_e gives
      k_x = k_e, k_theta = 2 k_e / v_r,max, k_y = k_e^2 / v_r,max^2.
    - linear_cascade: on a straight line its y_e has rate 0 whatever the gains (the
      persistent-excitation limitation), so the match is made on a turning reference with
      |omega_r| = omega_r,max = w: theta_e decays at c1, and (x_e, y_e) obey
      s^2 + c2 s + (1 + c3) w^2 = 0. c1 = k_mu (the rate of the cascade's mu), c2 = 2 k_e
      and c3 = max(0, k_e^2 / w^2 - 1) (0 when w = 0, and below 1e-6) put the slowest
      pole's real part at -k_e for |omega_r| = w.
    """
    k_e = cascade.k_e
    v_max = envelope.v_r_max
    w = envelope.omega_r_max
    c3 = max(0.0, k_e * k_e / (w * w) - 1.0) if w > 0.0 else 0.0
    if c3 < 1e-6:  # the envelope is sampled: |omega_r|max = k_e shows as k_e (1 - 1e-8)
        c3 = 0.0
    return {
        'cascade': cascade,
        'kanayama': KanayamaGains(k_x=k_e, k_y=k_e * k_e / (v_max * v_max),
                                  k_theta=2.0 * k_e / v_max),
        'linear_cascade': LinearCascadeGains(c1=cascade.k_mu, c2=2.0 * k_e, c3=c3),
    }


def parse_gain_overrides(texts: str | Sequence[str]) -> dict[str, dict[str, float]]:
    """Parse 'LAW:NAME=VALUE,...' (LAW: may be left out after the first) into a dict.

    'kanayama:k_x=1,k_y=0.5,linear_cascade:c3=0' gives
    {'kanayama': {'k_x': 1.0, 'k_y': 0.5}, 'linear_cascade': {'c3': 0.0}}. Several texts
    (a repeated --gains) are merged, each starting without a law. A gain given twice is
    an error. Every name is checked against its law; numbers are read as the scenario files
    read them (core.paramfile: `0x10` is 16, `1_0` is no number); the values are checked
    when the gains are built.
    """
    result: dict[str, dict[str, float]] = {}
    for text in [texts] if isinstance(texts, str) else texts:
        law: str | None = None
        for item in (part.strip() for part in text.split(',')):
            if not item:
                raise ConfigError(f'empty item in gains {text!r}')
            if ':' in item:
                law, _, item = item.partition(':')
                law_spec(law)
            if law is None:
                raise ConfigError(f'gain {item!r} has no law: write LAW:NAME=VALUE')
            name, sep, raw = item.partition('=')
            if not sep:
                raise ConfigError(f'gain {item!r} is not NAME=VALUE')
            if name not in LAWS[law].gain_names:
                raise ConfigError(f'{law}: unknown gain {name!r}; its gains are '
                                  f'{", ".join(LAWS[law].gain_names)}')
            value = ros_scalar(raw.strip())
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f'{law}: gain {name} = {raw!r} is not a number')
            if not math.isfinite(value):
                raise ConfigError(f'{law}: gain {name} must be finite, got {raw!r}')
            given = result.setdefault(law, {})
            if name in given:
                raise ConfigError(f'{law}: gain {name} is given twice ({given[name]:g} and '
                                  f'{raw}); give each gain once')
            given[name] = float(value)
    return result


def override_gains(gains: LawGains, values: Mapping[str, float]) -> LawGains:
    """Return gains with some values replaced (validated by the gains' own checks)."""
    spec = law_spec(gains.law)
    unknown = sorted(set(values) - set(spec.gain_names))
    if unknown:
        raise ConfigError(f'{gains.law}: unknown gain {unknown[0]!r}')
    merged = dict(zip(spec.gain_names, gains.values()))
    merged.update(values)
    return make_gains(gains.law, merged)
