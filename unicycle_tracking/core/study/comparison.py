"""Comparing tracking laws on one scenario: matched gains, the pure runs, the same metrics.

Every law gets the figures of docs/laws.md "Comparing fairly", computed by law_metrics from
the time series alone (so a run from the simulator and one read back from a bag are measured
the same way):

    ts_5cm, ts_1cm   first time after which ||e|| stays below 5 cm / 1 cm (None: never)
    max_e            max ||e||
    iae              integral of ||e|| dt (trapezoid)
    effort           integral of (v^2 + omega^2) dt (trapezoid)
    peak_v           max |v|;  peak_omega: max |omega|
    saturated_s      time during which a command limit was active
    converged        ||e|| < 1 cm at the last sample

Gains: each law's from the scenario (laws.matched_gains for a baseline gain it leaves unset),
then the user's overrides.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..errors import ConfigError
from ..law.registry import LAW_NAMES, LawGains, law_spec, override_gains
from ..limits import CommandLimits
from ..params.scenario import Scenario
from ..params.schema import PARAMETERS, check_value
from ..sim.pure import SimResult, simulate_sampled
from .metrics import settling_time

__all__ = [
    'CONVERGED_THRESHOLD',
    'LawMetrics',
    'LawRun',
    'METRIC_KEYS',
    'PureRuns',
    'comparison_data',
    'comparison_gains',
    'gains_dict',
    'law_metrics',
    'parse_laws',
    'run_law',
    'run_pure',
    'scenario_limits',
]

CONVERGED_THRESHOLD = 0.01
METRIC_KEYS = ('ts_5cm', 'ts_1cm', 'max_e', 'iae', 'effort', 'peak_v', 'peak_omega',
               'saturated_s', 'converged')


@dataclass(frozen=True)
class LawMetrics:
    """The comparison figures of one run (s, m, m s, m^2/s + rad^2/s, m/s, rad/s, s)."""

    ts_5cm: float | None
    ts_1cm: float | None
    max_e: float
    iae: float
    effort: float
    peak_v: float
    peak_omega: float
    saturated_s: float
    converged: bool

    def as_dict(self) -> dict[str, Any]:
        """Return the figures keyed by METRIC_KEYS (None for 'never')."""
        return asdict(self)


def _trapezoid(y: np.ndarray, t: np.ndarray) -> float:
    if len(t) < 2:
        return 0.0
    return float(np.sum((y[1:] + y[:-1]) * np.diff(t)) / 2.0)


def law_metrics(t: np.ndarray, e_x: np.ndarray, e_y: np.ndarray, v: np.ndarray,
                omega: np.ndarray, *, saturated_s: float = 0.0) -> LawMetrics:
    """Compute the comparison figures of a run from its samples."""
    if len(t) == 0:
        raise ValueError('a run with no samples has no metrics')
    e = np.hypot(e_x, e_y)
    return LawMetrics(
        ts_5cm=settling_time(t, e, 0.05),
        ts_1cm=settling_time(t, e, CONVERGED_THRESHOLD),
        max_e=float(e.max()),
        iae=_trapezoid(e, t),
        effort=_trapezoid(v * v + omega * omega, t),
        peak_v=float(np.abs(v).max()),
        peak_omega=float(np.abs(omega).max()),
        saturated_s=float(saturated_s),
        converged=bool(e[-1] < CONVERGED_THRESHOLD),
    )


def parse_laws(text: str) -> list[str]:
    """Parse a comma-separated list of law names (each once, each known)."""
    laws = [item.strip() for item in text.split(',') if item.strip()]
    if not laws:
        raise ConfigError('no law given: use a comma-separated list of '
                          f'{", ".join(LAW_NAMES)}')
    for name in laws:
        law_spec(name)
    if len(set(laws)) != len(laws):
        raise ConfigError(f'a law is listed twice in {text!r}')
    return laws


def comparison_gains(scenario: Scenario, laws: Sequence[str],
                     overrides: Mapping[str, Mapping[str, float]] | None = None
                     ) -> dict[str, LawGains]:
    """Return each law's gains: the scenario's (matched when unset), then the overrides."""
    overrides = overrides or {}
    stray = sorted(set(overrides) - set(laws))
    if stray:
        raise ConfigError(f'gains given for {stray[0]}, which is not among the laws compared')
    gains = {}
    for law in laws:
        base = scenario.gains_for(law)
        gains[law] = override_gains(base, overrides[law]) if law in overrides else base
    for law, values in overrides.items():  # then the schema's plausibility limits, as in files
        for name, value in values.items():
            check_value(PARAMETERS[f'gains.{name}'], value, f'--gains {law}')
    return gains


def scenario_limits(scenario: Scenario) -> CommandLimits:
    """Return the command limits the scenario gives the controller (limits.*; inf = none)."""
    from ..params.config import ControllerConfig

    return ControllerConfig.from_params(scenario.params, where=scenario.source).limits


@dataclass(frozen=True)
class LawRun:
    """One law's run of the scenario and its figures."""

    law: str
    gains: LawGains
    result: SimResult
    metrics: LawMetrics


@dataclass(frozen=True)
class PureRuns:
    """The pure runs of a comparison, one chunk per law (picklable, for any executor)."""

    scenario: Scenario
    laws: tuple[tuple[str, LawGains], ...]
    limits: CommandLimits

    @classmethod
    def build(cls, scenario: Scenario, gains: Mapping[str, LawGains]) -> PureRuns:
        """Return the runs of `gains` (law: gains) under the scenario's limits."""
        return cls(scenario, tuple(gains.items()), scenario_limits(scenario))


def run_law(runs: PureRuns, index: int) -> LawRun:
    """Run law `index` of `runs` on the sampled-data simulator: a pure function."""
    law, law_gains = runs.laws[index]
    sc = runs.scenario
    result = simulate_sampled(sc.profile, law_gains, sc.start, dt=sc.dt, duration=sc.duration,
                              limits=runs.limits)
    return LawRun(law, law_gains, result, law_metrics(
        result.t, result.e_x, result.e_y, result.v, result.omega,
        saturated_s=result.saturated_time))


def run_pure(scenario: Scenario, gains: Mapping[str, LawGains],
             mapper: Callable[[PureRuns], Sequence[LawRun]] | None = None
             ) -> dict[str, LawRun]:
    """Run the sampled-data simulator once per law, under the scenario's limits.

    mapper(runs) returns [run_law(runs, i) for each law i], computed anywhere (the
    command's --workers / --scheduler backend); by default here, one after the other.
    """
    runs = PureRuns.build(scenario, gains)
    done = (mapper(runs) if mapper is not None
            else [run_law(runs, i) for i in range(len(runs.laws))])
    return {run.law: run for run in done}


def gains_dict(gains: LawGains) -> dict[str, float]:
    """Return {gain name: value} of a law's gains."""
    return dict(zip(type(gains).names, gains.values()))


def comparison_data(runs: Mapping[str, LawRun]) -> dict[str, Any]:
    """Return the JSON of a comparison: laws.<law>.gains and laws.<law>.metrics."""
    return {'laws': {law: {'gains': gains_dict(run.gains), 'metrics': run.metrics.as_dict()}
                     for law, run in runs.items()}}
