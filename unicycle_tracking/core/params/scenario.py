"""Scenarios: loading ROS 2 parameter files into validated objects.

A scenario file is a ROS 2 parameter file (`node: {ros__parameters: {...}}`, with `/**`
for every node), so the same file is handed to each node with `--params-file`. Nested keys
flatten to dotted parameter names (`profile: {type: terms}` is `profile.type`). Every key is
declared once, in the schema (core.params.schema.PARAMETERS), with its type, default, range and
description, and the loader validates files against it; a key in the section of a node that
does not read it (core.params.config.node_parameters) is refused. The loader types values as ROS's
parameter parser does (core.paramfile: `1e9` is a double, `1` an integer), so a file means
the same to `simulate` as to the nodes; a key given twice is an error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
import math
import os
from pathlib import Path
import sys
from typing import Any, Callable, Mapping

from ..errors import ConfigError, CoreError, ScenarioError
from ..law.bounds import DEFAULT_Q1_FACTOR, BoundReport, compute_bounds
from ..law.cascade import Gains
from ..law.registry import LAW_NAMES, LAWS, LawGains, make_gains, matched_gains
from ..law.sampling import loop_periods, sampled_stability
from ..naming import ROOT, check_namespace, qualified_name
from ..paramfile import Located, parse_parameter_yaml
from ..reference.constant import ConstantTwist
from ..reference.envelope import Envelope
from ..reference.figure_eight import FigureEight
from ..reference.profile import Profile
from ..reference.spline import TrajectoryFile
from ..reference.terms import Rational, Sinusoid, TermsProfile, TimeSeries
from ..sim.diffdrive import DiffDriveConfig, OdomSchedule
from ..sim.pure import StartPose
from ..textfiles import SCENARIO_FILE_LIMIT, read_bounded
from .config import BaseConfig, node_parameters
from .schema import (
    NODE_NAMES, PARAMETERS, SPEED_MAX, SPEED_REASON, TURN_RATE_MAX, TURN_RATE_REASON, check_value)

__all__ = [
    'SHIPPED_SCENARIOS',
    'Scenario',
    'base_from_params',
    'load_parameter_file',
    'load_scenario',
    'namespaced_parameter_tree',
    'resolve_scenario_path',
    'sampling_warning',
    'scenario_from_params',
    'select_sections',
]

SHIPPED_SCENARIOS = ('curvilinear', 'straight_test1', 'straight_test2', 'spiral_comparative',
                     'real_base', 'skid_steer', 'skid_steer_calibrated', 'chaos')
_ROS_KEYS = ('use_sim_time', 'start_type_description_service')
_ROS_PREFIXES = ('qos_overrides.',)


@dataclass(frozen=True)
class Scenario:
    """A validated scenario: the reference, the start, the gains, the timing and envelope."""

    name: str
    dt: float
    duration: float
    profile: Profile
    start: StartPose
    gains: Gains
    envelope: Envelope
    source: str = '<parameters>'
    params: Mapping[str, Any] = field(default_factory=dict, repr=False)
    law: str = 'cascade'

    def bounds(self, *, q1_factor: float | None = None) -> BoundReport:
        """Return the Sec. 3.2.4 bounds for this scenario's (cascade) gains and envelope.

        q1_factor defaults to the scenario's monitor.q1_factor (the reading its monitor uses).
        """
        if q1_factor is None:
            q1_factor = float(self.params.get('monitor.q1_factor') or DEFAULT_Q1_FACTOR)
        return compute_bounds(self.gains, self.envelope, q1_factor=q1_factor)

    def gains_for(self, law: str) -> LawGains:
        """Return the gains of `law`: the scenario's gains.* values over the matched ones.

        The cascade's are `gains`. A baseline gain that the scenario does not set is matched
        to the cascade's k_e (laws.matched_gains, docs/laws.md, "Matched gains").
        """
        return _law_gains(law, self.gains, self.envelope, self.params)

    @property
    def law_gains(self) -> LawGains:
        """Return the gains of the scenario's own law."""
        return self.gains_for(self.law)


def _law_gains(law: str, cascade: Gains, envelope: Envelope, params: Mapping[str, Any]
               ) -> LawGains:
    if law == 'cascade':
        return cascade
    matched = matched_gains(cascade, envelope)[law]
    values = dict(zip(LAWS[law].gain_names, matched.values()))
    for name in LAWS[law].gain_names:
        given = _given_gain(params, name)
        if given is not None:
            values[name] = given
    return make_gains(law, values)


def _given_gain(params: Mapping[str, Any], name: str) -> Any:
    """Return a baseline gain the parameters set, or None for unset or the 'matched' default."""
    value = params.get(f'gains.{name}')
    return None if value is None or value == PARAMETERS[f'gains.{name}'].default else value

# ---------------------------------------------------------------------------------------
# Parameter files.

def _flatten(tree: Mapping[str, Any], prefix: str, where: str,
             flat: dict[str, Any] | None = None, lines: dict[str, int] | None = None,
             ) -> dict[str, Any]:
    """Flatten nested keys to dotted names; a name given twice (say, a.b and a: {b}) fails."""
    flat = {} if flat is None else flat
    lines = {} if lines is None else lines
    known = tree.lines if isinstance(tree, Located) else {}
    for key, value in tree.items():
        if not isinstance(key, str):
            raise ScenarioError(f'{where}: key {key!r} under {prefix or "ros__parameters"} '
                                'is not a string')
        name = f'{prefix}.{key}' if prefix else key
        if isinstance(value, Mapping):
            _flatten(value, name, where, flat, lines)
            continue
        line = known.get(key, 0)
        if name in flat:
            raise ScenarioError(
                f'{where}: duplicate key {name!r} at line {line} (first at line '
                f'{lines.get(name, 0)}); give each key once')
        flat[name] = value
        lines[name] = line
    return flat


def load_parameter_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter file into {section: {dotted name: value}}; check every key."""
    path = Path(path)
    data = read_bounded(path, limit=SCENARIO_FILE_LIMIT, what='scenario file',
                        error=ScenarioError)
    try:
        text = data.decode('utf-8')
    except UnicodeDecodeError as exc:
        raise ScenarioError(
            f'{path}: not a UTF-8 text file (byte 0x{exc.object[exc.start]:02x} at offset '
            f'{exc.start}); a scenario is a YAML parameter file') from None
    tree = parse_parameter_yaml(text, str(path))
    if not isinstance(tree, Mapping) or not tree:
        raise ScenarioError(
            f'{path}: a scenario is a ROS 2 parameter file: a mapping of node names '
            '(or /**) to {ros__parameters: {...}}')
    sections: dict[str, dict[str, Any]] = {}
    for section, body in tree.items():
        key = _section_key(str(section), path)
        if key in sections:
            raise ScenarioError(f'{path}: section {section!r} is given twice (as {key} and '
                                f'/{key}); give each node once')
        if not isinstance(body, Mapping) or set(body) != {'ros__parameters'}:
            raise ScenarioError(f'{path}: section {section!r} must hold exactly ros__parameters')
        params = body['ros__parameters']
        if not isinstance(params, Mapping):
            raise ScenarioError(f'{path}: {section}.ros__parameters must be a mapping')
        where = f'{path}: {section}'
        flat = _flatten(params, '', where)
        for name, value in flat.items():
            if name in _ROS_KEYS or name.startswith(_ROS_PREFIXES):
                continue
            spec = PARAMETERS.get(name)
            if spec is None:
                raise ScenarioError(f'{where}: unknown key {name!r}' + _suggest(name))
            flat[name] = check_value(spec, value, where)
            if key != '/**':
                _check_reader(key.rpartition('/')[2], name, where)
        sections[key] = flat
    return sections


def _section_key(section: str, path: Path) -> str:
    """Return a section's key: `/**`, `node` (also for `/node`), or `/ns/node` in a namespace."""
    if section == '/**':
        return section
    namespace, _, node = ('/' + section.lstrip('/')).rpartition('/')
    if node not in NODE_NAMES:
        raise ScenarioError(
            f'{path}: unknown section {section!r}; use /**, one of {", ".join(NODE_NAMES)}, '
            'or one of them in a namespace (/r1/tracking_controller)')
    if not namespace:
        return node
    try:
        return qualified_name(check_namespace(namespace), node)
    except ConfigError as exc:
        raise ScenarioError(f'{path}: section {section!r}: {exc}') from None


def select_sections(sections: Mapping[str, Mapping[str, Any]], namespace: str = ROOT
                    ) -> dict[str, dict[str, Any]]:
    """Return the sections that the nodes of one robot read, by node name, and /**.

    A node in `namespace` reads /**, its own section (`tracking_controller`), and the section
    of its fully qualified name (`/r1/tracking_controller`), which wins where both give a key.
    Sections of other namespaces are left out.
    """
    selected: dict[str, dict[str, Any]] = {}
    for key, params in sections.items():
        if key == '/**' or not key.startswith('/'):
            selected.setdefault(key, {}).update(params)
    if namespace != ROOT:
        for node in NODE_NAMES:
            own = sections.get(qualified_name(namespace, node))
            if own is not None:
                selected.setdefault(node, {}).update(own)
    return selected


def namespaced_parameter_tree(sections: Mapping[str, Mapping[str, Any]], namespace: str
                              ) -> dict[str, Any]:
    """Return a parameter file's tree for one robot's nodes in `namespace` (for --params-file).

    rcl gives a node the section of its fully qualified name only: a `tracking_controller`
    section does not reach /r1/tracking_controller. So each selected node section is written
    under `/ns/node`, with its dotted names nested again.
    """
    tree: dict[str, Any] = {}
    for key, params in select_sections(sections, namespace).items():
        nested: dict[str, Any] = {}
        for name, value in params.items():
            *parents, leaf = name.split('.')
            level = nested
            for part in parents:
                level = level.setdefault(part, {})
            level[leaf] = list(value) if isinstance(value, tuple) else value
        section = key if key == '/**' else qualified_name(namespace, key)
        tree[section] = {'ros__parameters': nested}
    return tree


def _check_reader(node: str, name: str, where: str) -> None:
    """Refuse a key in the section of a node that does not read it (it would be ignored)."""
    readers = node_parameters()
    if name in readers[node]:
        return
    others = [n for n, names in readers.items() if name in names]
    raise ScenarioError(
        f'{where}: {name} is not a parameter of {node}, which would ignore it; '
        + (f'{" and ".join(others)} read{"s" if len(others) == 1 else ""} it: put it under /** '
           f'or {"their sections" if len(others) > 1 else "its section"}' if others
           else 'no node reads it: put it under /** (the offline tools read it there)'))


def _suggest(name: str) -> str:
    import difflib

    close = difflib.get_close_matches(name, PARAMETERS, n=1)
    return f' (did you mean {close[0]!r}?)' if close else ''


def merge_sections(sections: Mapping[str, Mapping[str, Any]], where: str) -> dict[str, Any]:
    """Merge /** and every node section into one flat dict.

    Two sections that give one key different values are an error, even /** and a node: the
    nodes would then run with different values (say, dt) and no simulation could match.
    """
    merged: dict[str, Any] = dict(sections.get('/**', {}))
    owner = {name: '/**' for name in merged}
    for section, params in sections.items():
        if section == '/**' or section.startswith('/'):
            continue  # a namespace's sections: select_sections applies them
        for name, value in params.items():
            if name in merged and merged[name] != value:
                raise ScenarioError(
                    f'{where}: {name} is {merged[name]!r} in {owner[name]} but {value!r} in '
                    f'{section}; a scenario needs one value')
            merged[name] = value
            owner[name] = section
    return merged


def resolve_scenario_path(name_or_path: str | Path) -> Path:
    """Return the file of a shipped scenario name, or the given path if it exists."""
    path = Path(name_or_path)
    if path.suffix in ('.yaml', '.yml') or path.exists() or os.sep in str(name_or_path):
        if not path.exists():
            raise ScenarioError(f'{path}: no such scenario file')
        return path
    for folder in config_dirs():
        candidate = folder / f'{name_or_path}.yaml'
        if candidate.exists():
            return candidate
    raise ScenarioError(
        f'unknown scenario {str(name_or_path)!r}: give a YAML path or one of '
        f'{", ".join(SHIPPED_SCENARIOS)}')


def config_dirs() -> list[Path]:
    """Return where shipped scenarios live: the sources, then the share/ of each prefix.

    The prefixes are AMENT_PREFIX_PATH's (a colcon or ROS install), then this Python's (where
    `pip install` puts setup.py's data_files).
    """
    folders = [Path(__file__).resolve().parents[3] / 'config']
    prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
    for prefix in (*prefixes, sys.prefix):
        folders.append(Path(prefix) / 'share' / 'unicycle_tracking' / 'config')
    return [folder for folder in folders if folder.is_dir()]


def load_scenario(name_or_path: str | Path, *, namespace: str = ROOT, **overrides: Any
                  ) -> Scenario:
    """Load a scenario by shipped name or path; overrides replace flat parameters by name.

    Overrides use the dotted names with '.' written as '__' (e.g. gains__k_e=0.4) or are
    given through a dict: load_scenario(path, **{'gains.k_e': 0.4}). `namespace` is the
    robot's: its sections (`/r1/tracking_controller`) apply over the plain node sections.
    """
    path = resolve_scenario_path(name_or_path)
    merged = merge_sections(select_sections(load_parameter_file(path), namespace), str(path))
    for key, value in overrides.items():
        name = key.replace('__', '.')
        spec = PARAMETERS.get(name)
        if spec is None:
            raise ScenarioError(f'override: unknown parameter {name!r}' + _suggest(name))
        merged[name] = check_value(spec, value, 'override')
    _check_envelope_given(merged, str(path))
    return scenario_from_params(merged, source=str(path), base_dir=path.parent)


def _check_envelope_given(params: Mapping[str, Any], source: str) -> None:
    """Refuse `envelope.from_profile: false` without every envelope value.

    The schema's defaults for them are placeholders, not an envelope: bounds computed from
    them would describe some other reference. (Files only: a node sees a parameter left at
    its default as not given, and its file was checked by `run` before.)
    """
    if _get(params, 'envelope.from_profile'):
        return
    missing = [name for name in _ENVELOPE_KEYS if name not in params]
    if missing:
        raise ScenarioError(
            f'{source}: envelope.from_profile is false but {", ".join(missing)} '
            f'{"is" if len(missing) == 1 else "are"} not given; give every one of '
            f'{", ".join(_ENVELOPE_KEYS)}, or take the envelope from the profile')


# ---------------------------------------------------------------------------------------
# From flat parameters to objects (used for files and for ROS parameters alike).

def _get(params: Mapping[str, Any], name: str) -> Any:
    value = params.get(name)
    return PARAMETERS[name].default if value is None else value


def _wrapped(angle: float) -> float:
    """Return an input angle in (-pi, pi]: unchanged if it is there, else wrapped.

    math.remainder is exact for any double (fmod(angle + pi, ...) would lose the pi to
    rounding when the angle is huge).
    """
    if -math.pi < angle <= math.pi:
        return angle
    wrapped = math.remainder(angle, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def _series(params: Mapping[str, Any], prefix: str, where: str) -> TimeSeries:
    def arr(key: str) -> list[float] | None:
        value = params.get(f'{prefix}.{key}')
        return None if value is None else list(value)

    sinusoids = tuple(Sinusoid(amplitude, frequency, _wrapped(phase))
                      for amplitude, frequency, phase in _columns(
                          arr, ('sin_amplitude', 'sin_frequency'), 'sin_phase', prefix, where))
    rationals = tuple(Rational(a, b, c) for b, c, a in _columns(
        arr, ('rational_b', 'rational_c'), 'rational_a', prefix, where))
    return TimeSeries(float(_get(params, f'{prefix}.constant')), sinusoids, rationals)


def _columns(
    arr: Callable[[str], list[float] | None], required: tuple[str, str], optional: str,
    prefix: str, where: str,
) -> list[tuple[float, float, float]]:
    """Zip one family of term arrays into rows (required..., optional), checking lengths.

    The two required arrays go together; the optional one defaults to zeros.
    """
    first, second, extra = arr(required[0]), arr(required[1]), arr(optional)
    if (first is None) != (second is None):
        raise ScenarioError(f'{where}: {prefix}.{required[0]} and {required[1]} go together')
    if first is None or second is None:
        if extra is not None:
            raise ScenarioError(f'{where}: {prefix}.{optional} given without {required[0]}')
        return []
    extra = extra if extra is not None else [0.0] * len(first)
    if not len(first) == len(second) == len(extra):
        raise ScenarioError(
            f'{where}: {prefix}.{required[0]}, {required[1]} and {optional} need equal '
            f'lengths, got {len(first)}, {len(second)}, {len(extra)}')
    return list(zip(first, second, extra))


_TYPE_KEYS = {
    'constant_twist': ('profile.v', 'profile.omega', 'profile.x0', 'profile.y0',
                       'profile.theta0'),
    'terms': ('profile.x0', 'profile.y0', 'profile.theta0'),
    'figure_eight': ('profile.a', 'profile.b', 'profile.period', 'profile.cx', 'profile.cy'),
    'file': ('profile.path',),
}


def profile_from_params(
    params: Mapping[str, Any], *, where: str = '<parameters>', base_dir: Path | None = None
) -> Profile:
    """Build the reference profile from flat parameters."""
    kind = _get(params, 'profile.type')
    allowed = set(_TYPE_KEYS[kind])
    if kind == 'terms':
        allowed |= {n for n in PARAMETERS if n.startswith(('profile.v_r.', 'profile.omega_r.'))}
    stray = sorted(n for n in params if n.startswith('profile.') and n != 'profile.type'
                   and n not in allowed)
    if stray:
        raise ScenarioError(f'{where}: {stray[0]} does not apply to profile.type {kind}')
    g = partial(_get, params)
    try:
        if kind == 'constant_twist':
            return ConstantTwist(g('profile.v'), g('profile.omega'), g('profile.x0'),
                                 g('profile.y0'), _wrapped(g('profile.theta0')))
        if kind == 'terms':
            return TermsProfile(
                _series(params, 'profile.v_r', where), _series(params, 'profile.omega_r', where),
                g('profile.x0'), g('profile.y0'), _wrapped(g('profile.theta0')))
        if kind == 'figure_eight':
            return FigureEight(g('profile.a'), g('profile.b'), g('profile.period'),
                               g('profile.cx'), g('profile.cy'))
        text = g('profile.path')
        if not text.strip():  # checked before Path(), which turns '' into '.'
            raise ScenarioError(f'{where}: profile.path is required for profile.type file')
        path = Path(text)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        return TrajectoryFile.from_csv(str(path), check_until=g('duration'))
    except ScenarioError:
        raise
    except CoreError as exc:
        raise ScenarioError(f'{where}: profile: {exc}') from None


_ENVELOPE_KEYS = ('envelope.v_r_min', 'envelope.v_r_max', 'envelope.omega_r_max')


def scenario_from_params(
    params: Mapping[str, Any], *, source: str = '<parameters>', base_dir: Path | None = None
) -> Scenario:
    """Build and validate a Scenario from flat parameters (file or ROS)."""
    g = partial(_get, params)
    profile = profile_from_params(params, where=source, base_dir=base_dir)
    duration = g('duration')
    dt = g('dt')
    if dt > duration:
        raise ScenarioError(f'{source}: dt ({dt}) is longer than duration ({duration})')
    try:
        gains = Gains(g('gains.k_e'), g('gains.k_mu'))
        # Angles are wrapped on input: a heading of 1e20 rad would swallow every update.
        start = StartPose(g('start.x'), g('start.y'), _wrapped(g('start.theta')))
        # Past its last row a file has no reference (the generator would fail there), with
        # or without the envelope taken from it.
        if isinstance(profile, TrajectoryFile) and duration > profile.t_end + 1e-9:
            raise ScenarioError(
                f'{source}: duration ({duration} s) is longer than the trajectory file '
                f'({profile.t_end:g} s)')
        if g('envelope.from_profile'):
            envelope = profile.envelope(duration)
        else:
            envelope = Envelope(g('envelope.v_r_min'), g('envelope.v_r_max'),
                                g('envelope.omega_r_max'))
    except ScenarioError:
        raise
    except CoreError as exc:
        raise ScenarioError(f'{source}: {exc}') from None
    _check_plausible(envelope, source)
    _check_loop_stability(params, gains, source)
    law = g('law')
    if g('slip_compensation') != 'none' and law != 'cascade':
        raise ScenarioError(f'{source}: slip_compensation: {g("slip_compensation")} '
                            f'applies to the cascade law only, not to {law}')
    for name in LAW_NAMES:  # every law whose gains are given, and the scenario's own
        given = any(_given_gain(params, gain) is not None for gain in LAWS[name].gain_names)
        if name == law or given:
            try:
                _law_gains(name, gains, envelope, params)
            except CoreError as exc:
                raise ScenarioError(f'{source}: gains: {exc}') from None
    return Scenario(
        name=g('scenario'), dt=dt, duration=duration, profile=profile, start=start,
        gains=gains, envelope=envelope, source=source, params=dict(params), law=law)


def _check_plausible(envelope: Envelope, source: str) -> None:
    """Refuse a reference faster or turning faster than any ground robot (see SPEED_MAX)."""
    if envelope.v_r_max > SPEED_MAX:
        raise ScenarioError(f'{source}: the reference reaches v_r = {envelope.v_r_max:.3g} m/s '
                            f'over the duration: {SPEED_REASON}')
    if envelope.omega_r_max > TURN_RATE_MAX:
        raise ScenarioError(f'{source}: the reference turns at up to |omega_r| = '
                            f'{envelope.omega_r_max:.3g} rad/s over the duration: '
                            f'{TURN_RATE_REASON}')


def _loop_period(params: Mapping[str, Any]) -> tuple[str, float]:
    """Return the longest control period the scenario's loop runs at: (what, seconds)."""
    g = partial(_get, params)
    periods = loop_periods(dt=g('dt'), mode=g('mode'), control_trigger=g('control_trigger'),
                           control_rate=g('control_rate'), plant_rate=g('plant_rate'))
    return max(periods, key=lambda item: item[1])


def _check_loop_stability(params: Mapping[str, Any], gains: Gains, source: str) -> None:
    """Refuse gains whose sampled loop is unstable at the scenario's control period."""
    what, period = _loop_period(params)
    result = sampled_stability(gains.k_e, gains.k_mu, period)
    if not result.stable:
        raise ScenarioError(
            f'{source}: gains: the sampled loop is unstable at the control period {what} = '
            f'{period:.3g} s: {result.describe()}; lower gains.k_e, gains.k_mu or the period')


def sampling_warning(scenario: Scenario) -> str | None:
    """Return a warning when the scenario's sampled loop rings (k·dt above 1), else None."""
    what, period = _loop_period(scenario.params)
    result = sampled_stability(scenario.gains.k_e, scenario.gains.k_mu, period)
    if not result.caution:
        return None
    return (f'{scenario.name}: the sampled loop rings at the control period {what} = '
            f'{period:.3g} s: {result.describe()}; the bounds assume continuous time')


def base_from_params(params: Mapping[str, Any], *, where: str = '<parameters>'
                     ) -> tuple[DiffDriveConfig, OdomSchedule]:
    """Build diff_drive_base's model configuration and odometry clock from flat parameters.

    Through core.params.config.BaseConfig (the schema's defaults for what is not given); raises
    ScenarioError naming where and the parameter.
    """
    config = BaseConfig.from_params(params, where=where)
    try:
        return config.model(), config.schedule()
    except ConfigError as exc:
        raise ScenarioError(f'{where}: base.{exc}') from None
