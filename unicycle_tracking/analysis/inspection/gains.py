"""Where the gains come from: --scenario, else run.json beside the bag, else --k-e/--k-mu.

With them come the envelope and the run's timing (dt, duration, realtime) and law.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...core.errors import CoreError
from ...core.law.cascade import Gains
from ...core.params.scenario import Scenario, load_scenario, resolve_scenario_path
from ...core.reference.envelope import Envelope
from .errors import InspectError
from .run_info import read_run_info, recorded_namespace, run_info_path

__all__ = ['GainSource', 'envelope_of', 'resolve_gains']


@dataclass(frozen=True)
class GainSource:
    """Where the gains, the envelope and the run's timing came from."""

    gains: Gains
    source: str
    scenario: Scenario | None = None
    name: str | None = None
    envelope: Envelope | None = None
    envelope_source: str | None = None
    dt: float | None = None
    duration: float | None = None
    realtime: bool | None = None
    law: str = 'cascade'  # the law the run used (run.json); the bounds are the cascade's


def envelope_of(data: Any) -> Envelope | None:
    """Return the envelope in a mapping of v_r_min, v_r_max, omega_r_max (None: none valid)."""
    try:
        return Envelope(float(data['v_r_min']), float(data['v_r_max']),
                        float(data['omega_r_max']))
    except (CoreError, KeyError, TypeError, ValueError):
        return None


def resolve_gains(
    bag: Path, *, scenario: str | None = None, k_e: float | None = None,
    k_mu: float | None = None,
) -> GainSource:
    """Return the gains for a bag: --scenario, else run.json, else --k-e/--k-mu.

    --k-e/--k-mu override whichever source gives the rest. Raises InspectError if there
    is no source of gains.
    """
    gain_overrides = {k: v for k, v in (('gains.k_e', k_e), ('gains.k_mu', k_mu))
                      if v is not None}
    flags = ' (gains from --k-e/--k-mu)' if gain_overrides else ''
    sc: Scenario | None
    if scenario is not None:
        path = resolve_scenario_path(scenario)
        sc = load_scenario(path, **{k: float(v) for k, v in gain_overrides.items()})
        return GainSource(sc.gains, f'scenario {path}{flags}', sc, sc.name, sc.envelope,
                          'scenario', sc.dt, sc.duration, None)
    info_path = run_info_path(bag)
    if info_path.exists():
        info = read_run_info(info_path)
        try:
            gains = Gains(float(info['gains']['k_e']), float(info['gains']['k_mu']))
            if gain_overrides:
                gains = Gains(float(gain_overrides.get('gains.k_e', gains.k_e)),
                              float(gain_overrides.get('gains.k_mu', gains.k_mu)))
        except (CoreError, KeyError, TypeError, ValueError) as exc:
            raise InspectError(f'{info_path}: bad gains in run.json: {exc}') from None
        try:
            overrides = {str(k): v for k, v in dict(info.get('overrides') or {}).items()}
            sc = load_scenario(info['scenario_file'], namespace=recorded_namespace(bag),
                               **overrides)
        except (CoreError, KeyError, TypeError, ValueError):
            sc = None  # the scenario file moved: run.json alone still has what we need
        envelope = envelope_of(info.get('envelope') or {})
        env_source = 'run.json'
        if envelope is None and sc is not None:
            envelope, env_source = sc.envelope, 'scenario'

        def num(key: str) -> float | None:
            value = info.get(key)
            return float(value) if isinstance(value, (int, float)) else None

        realtime = info.get('realtime')
        law = info.get('law')
        return GainSource(gains, f'run.json {info_path}{flags}', sc,
                          info.get('scenario') or (sc.name if sc else None), envelope,
                          env_source if envelope is not None else None, num('dt'),
                          num('duration'), realtime if isinstance(realtime, bool) else None,
                          law if isinstance(law, str) else 'cascade')
    if k_e is not None and k_mu is not None:
        try:
            gains = Gains(float(k_e), float(k_mu))
        except CoreError as exc:
            raise InspectError(f'bad gains: {exc}') from None
        return GainSource(gains, 'command line')
    missing = 'give both --k-e and --k-mu' if gain_overrides else \
        'give --scenario NAME|PATH or --k-e and --k-mu'
    raise InspectError(f'{bag}: no gains to recompute the run with: no run.json beside the '
                       f'bag ({info_path}); {missing}')
