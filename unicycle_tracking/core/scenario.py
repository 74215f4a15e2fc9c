"""Scenarios: the parameter schema, and loading ROS 2 parameter files into validated objects.

A scenario file is a ROS 2 parameter file (`node: {ros__parameters: {...}}`, with `/**`
for every node), so the same file is handed to each node with `--params-file`. Nested keys
flatten to dotted parameter names (`profile: {type: terms}` is `profile.type`). Every key is
declared once, in PARAMETERS, with its type, default, range and description: the nodes build
their ROS parameter descriptors from this table, and the loader validates files against it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
import math
import os
from pathlib import Path
from typing import Any, Callable, Mapping

import yaml

from .bounds import BoundReport, compute_bounds
from .errors import CoreError, ScenarioError
from .law import Gains
from .profiles import (
    ConstantTwist, Envelope, FigureEight, Profile, Rational, Sinusoid, TermsProfile,
    TimeSeries, TrajectoryFile)
from .simulator import StartPose

__all__ = [
    'NODE_NAMES',
    'PARAMETERS',
    'ParamSpec',
    'SHIPPED_SCENARIOS',
    'Scenario',
    'load_parameter_file',
    'load_scenario',
    'resolve_scenario_path',
    'scenario_from_params',
]

NODE_NAMES = (
    'reference_generator', 'kinematic_plant', 'tracking_controller', 'recorder',
    'diff_drive_base')
SHIPPED_SCENARIOS = ('curvilinear', 'straight_test1', 'straight_test2', 'spiral_comparative')
PROFILE_TYPES = ('constant_twist', 'terms', 'figure_eight', 'file')
INF = math.inf


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, type ('double', 'integer', 'bool', 'string', 'double_array')."""

    name: str
    type: str
    default: Any
    description: str
    low: float = -INF
    high: float = INF
    read_only: bool = False
    choices: tuple[str, ...] = ()


def _terms(prefix: str, what: str) -> list[ParamSpec]:
    return [
        ParamSpec(f'{prefix}.constant', 'double', 0.0, f'{what}: constant term'),
        ParamSpec(f'{prefix}.sin_amplitude', 'double_array', None,
                  f'{what}: sinusoid amplitudes A_i of A_i sin(f_i t + phi_i)'),
        ParamSpec(f'{prefix}.sin_frequency', 'double_array', None,
                  f'{what}: sinusoid angular frequencies f_i (rad/s)'),
        ParamSpec(f'{prefix}.sin_phase', 'double_array', None,
                  f'{what}: sinusoid phases phi_i (rad); zeros when omitted'),
        ParamSpec(f'{prefix}.rational_a', 'double_array', None,
                  f'{what}: a_i of rational terms a_i + b_i / (t + c_i); zeros when omitted'),
        ParamSpec(f'{prefix}.rational_b', 'double_array', None, f'{what}: b_i of rational terms'),
        ParamSpec(f'{prefix}.rational_c', 'double_array', None,
                  f'{what}: c_i > 0 of rational terms'),
    ]


_SPECS = [
    ParamSpec('scenario', 'string', 'custom', 'name of the scenario', read_only=True),
    ParamSpec('dt', 'double', 0.01, 'control period and lockstep step (s)', 1e-5, 1.0,
              read_only=True),
    ParamSpec('duration', 'double', 20.0, 'length of the run (s)', 1e-3, 1e6, read_only=True),
    ParamSpec('profile.type', 'string', 'constant_twist', 'reference profile type',
              read_only=True, choices=PROFILE_TYPES),
    ParamSpec('profile.x0', 'double', 0.0, 'reference x at t = 0 (m), odom frame', read_only=True),
    ParamSpec('profile.y0', 'double', 0.0, 'reference y at t = 0 (m), odom frame', read_only=True),
    ParamSpec('profile.theta0', 'double', 0.0, 'reference heading at t = 0 (rad)',
              read_only=True),
    ParamSpec('profile.v', 'double', 1.0, 'constant_twist: v_r (m/s), > 0', read_only=True),
    ParamSpec('profile.omega', 'double', 0.0, 'constant_twist: omega_r (rad/s)', read_only=True),
    *_terms('profile.v_r', 'terms: v_r(t) (m/s)'),
    *_terms('profile.omega_r', 'terms: omega_r(t) (rad/s)'),
    ParamSpec('profile.a', 'double', 2.0, 'figure_eight: x half-width a (m)', read_only=True),
    ParamSpec('profile.b', 'double', 1.0, 'figure_eight: y half-height b (m)', read_only=True),
    ParamSpec('profile.period', 'double', 30.0, 'figure_eight: period (s)', read_only=True),
    ParamSpec('profile.cx', 'double', 0.0, 'figure_eight: centre x (m)', read_only=True),
    ParamSpec('profile.cy', 'double', 0.0, 'figure_eight: centre y (m)', read_only=True),
    ParamSpec('profile.path', 'string', '',
              'file: CSV with t,x,y,theta[,v,omega]; relative to the scenario file',
              read_only=True),
    ParamSpec('start.x', 'double', 0.0, 'robot x at t = 0 (m), odom frame', read_only=True),
    ParamSpec('start.y', 'double', 0.0, 'robot y at t = 0 (m), odom frame', read_only=True),
    ParamSpec('start.theta', 'double', 0.0, 'robot heading at t = 0 (rad)', read_only=True),
    ParamSpec('gains.k_e', 'double', 0.5, 'position-error gain k_e (1/s), > 0', 0.0, INF),
    ParamSpec('gains.k_mu', 'double', 3.3, 'orientation gain k_mu (1/s), > 0', 0.0, INF),
    ParamSpec('envelope.from_profile', 'bool', True,
              'take (v_r_min, v_r_max, omega_r_max) from the profile over the duration'),
    ParamSpec('envelope.v_r_min', 'double', 1.0, 'envelope override: v_r_min (m/s)', 0.0, INF),
    ParamSpec('envelope.v_r_max', 'double', 1.0, 'envelope override: v_r_max (m/s)', 0.0, INF),
    ParamSpec('envelope.omega_r_max', 'double', 0.0, 'envelope override: max |omega_r| (rad/s)',
              0.0, INF),
    # How the nodes run. (Declared here too, so that files are checked against one table.)
    ParamSpec('mode', 'string', 'lockstep',
              'lockstep: the plant owns sim time and waits for each command; realtime: timers',
              read_only=True, choices=('lockstep', 'realtime')),
    ParamSpec('cmd_vel_type', 'string', 'twist_stamped',
              'cmd_vel message: geometry_msgs/TwistStamped or geometry_msgs/Twist',
              read_only=True, choices=('twist_stamped', 'twist')),
    ParamSpec('odom_frame_id', 'string', 'odom', 'fixed frame of odom and reference (REP-105)',
              read_only=True),
    ParamSpec('base_frame_id', 'string', 'base_link', 'robot body frame (REP-105)',
              read_only=True),
    ParamSpec('reference_rate', 'double', 100.0, 'realtime: reference publishing rate (Hz)',
              0.1, 10000.0, read_only=True),
    ParamSpec('start_with', 'string', 'tracking_controller',
              'realtime: the reference starts (t = 0) when this lifecycle node is active; '
              "'' starts it when reference has a subscriber", read_only=True),
    ParamSpec('plant_rate', 'double', 100.0, 'realtime: plant integration and odom rate (Hz)',
              0.1, 10000.0, read_only=True),
    ParamSpec('cmd_timeout', 'double', 0.5,
              'realtime: the plant holds a command this long (s), then stops', 1e-3, 1e3,
              read_only=True),
    ParamSpec('lockstep_retry', 'double', 1.0,
              'lockstep: the plant re-sends a step if no command came within this time (s)',
              1e-3, 1e3, read_only=True),
    ParamSpec('wait_for_peers', 'bool', True,
              'lockstep: the plant starts only when its peers are matched', read_only=True),
    ParamSpec('wait_for_nodes', 'string_array', None,
              'lockstep: the plant also waits for these nodes to subscribe to /clock (and '
              'for every subscriber of odom and /clock to be matched)', read_only=True),
    ParamSpec('control_trigger', 'string', 'odom',
              'realtime: compute on each odometry message, or on a timer at control_rate',
              read_only=True, choices=('odom', 'timer')),
    ParamSpec('control_rate', 'double', 50.0, 'realtime, timer trigger: control rate (Hz)',
              0.1, 10000.0, read_only=True),
    ParamSpec('odom_timeout', 'double', 0.5,
              'realtime: odometry older than this (s) stops the robot', 1e-3, 1e3),
    ParamSpec('autostart', 'bool', False,
              'activate the (lifecycle) controller at start-up instead of waiting',
              read_only=True),
    ParamSpec('anchor_to_robot', 'bool', False,
              'on activation, move the reference so that it starts at the robot pose '
              '(otherwise absolute coordinates in odom)', read_only=True),
    ParamSpec('publish_state', 'bool', True, 'publish tracking/error and tracking/state'),
    ParamSpec('monitor.q1_factor', 'double', 1.0,
              'q1 = q1_factor v_r_max in (55): 1 reproduces the printed bounds, 2 the proof',
              0.1, 10.0, read_only=True),
    ParamSpec('limits.v_max', 'double', INF, 'limit on |v| after the law (m/s; inf = none)',
              0.0, INF),
    ParamSpec('limits.omega_max', 'double', INF, 'limit on |omega| (rad/s; inf = none)', 0.0, INF),
    ParamSpec('limits.accel_max', 'double', INF, 'limit on |dv/dt| (m/s^2; inf = none)', 0.0, INF),
    ParamSpec('limits.alpha_max', 'double', INF, 'limit on |domega/dt| (rad/s^2; inf = none)',
              0.0, INF),
    # Trajectories received at run time (core/trajectory.py).
    ParamSpec('trajectory.initial', 'string', 'profile',
              "the generator's first trajectory: the scenario's profile, or none (wait for "
              'reference_trajectory)', read_only=True, choices=('profile', 'none')),
    ParamSpec('trajectory.v_max', 'double', 0.5,
              'an untimed nav_msgs/Path is timed at up to this speed (m/s)', 1e-3, 1e3,
              read_only=True),
    ParamSpec('trajectory.accel_max', 'double', 0.5,
              'an untimed nav_msgs/Path speeds up and slows down at this rate (m/s^2)', 1e-3,
              1e3, read_only=True),
    ParamSpec('trajectory.v_min', 'double', 0.05,
              'an untimed nav_msgs/Path starts and ends at this speed (m/s; v_r > 0)', 1e-4,
              1e3, read_only=True),
    # The end of the trajectory (core/ending.py).
    ParamSpec('end_behavior', 'string', 'stop',
              'past the end of the trajectory: stop (command zero) or hold (regulate to the '
              'final reference pose for end_hold_time, then stop)', read_only=True,
              choices=('stop', 'hold')),
    ParamSpec('end_hold_time', 'double', 2.0,
              'end_behavior hold: how long to regulate to the final pose (s)', 0.0, 1e6,
              read_only=True),
    ParamSpec('reference_timeout', 'double', 0.5,
              'realtime: a reference older than this (s) than the odometry is lost: the robot '
              'stops as at the end of the trajectory', 1e-3, 1e3, read_only=True),
    ParamSpec('end_zero_time', 'double', 1.0,
              'after the stop, zero is published this long (s), then the controller is silent',
              0.0, 1e6, read_only=True),
    # The recorder (nodes/recorder.py declares these itself; listed so that files can set them).
    ParamSpec('topics', 'string_array', None,
              "recorder: the topics to record (default: the stack's; ['all'] records every "
              'topic); this replaces the list, extra_topics adds to it', read_only=True),
    ParamSpec('extra_topics', 'string_array', None,
              "recorder: topics recorded besides `topics`, e.g. a base's ground truth, /tf or "
              '/imu (run --record-topic adds to them)', read_only=True),
    ParamSpec('flush_interval', 'double', 0.25,
              'recorder: seconds between flushes to disk (the most a killed recorder loses)',
              0.0, 60.0, read_only=True),
    # --- diff_drive_base: the realistic base (core/diffdrive.py; realtime only) ---------------
    ParamSpec('base.wheel_radius', 'double', 0.05, 'base: wheel radius r (m)', 1e-4, 10.0,
              read_only=True),
    ParamSpec('base.wheel_separation', 'double', 0.3,
              'base: distance b between the wheel contact points (m)', 1e-3, 100.0,
              read_only=True),
    ParamSpec('base.wheel_speed_max', 'double', 50.0,
              'base: limit on each |wheel speed| (rad/s; inf = none); both wheels are scaled '
              'together, keeping the curvature', 1e-3, INF, read_only=True),
    ParamSpec('base.accel_max', 'double', INF,
              "base: limit on the commanded |dv/dt| (m/s^2; inf = none), as diff_drive_"
              "controller's linear.x.max_acceleration", 1e-3, INF, read_only=True),
    ParamSpec('base.alpha_max', 'double', INF,
              'base: limit on the commanded |domega/dt| (rad/s^2; inf = none), as '
              'angular.z.max_acceleration', 1e-3, INF, read_only=True),
    ParamSpec('base.motor_time_constant', 'double', 0.05,
              'base: first-order lag tau of each wheel speed (s; 0 = ideal motor)', 0.0, 10.0,
              read_only=True),
    ParamSpec('base.encoder_ticks', 'integer', 4096,
              'base: encoder ticks per wheel revolution (0 = no quantisation)', 0, 1e9,
              read_only=True),
    ParamSpec('base.encoder_noise', 'double', 0.0,
              'base: std of the encoder error increment per physics sub-step (rad; a random '
              'walk, like slip)', 0.0, 1.0, read_only=True),
    ParamSpec('base.seed', 'integer', 0, 'base: seed of the encoder noise', 0, 2 ** 31 - 1,
              read_only=True),
    ParamSpec('base.velocity_window', 'integer', 10,
              'base: sub-steps in the rolling mean of the odometry twist', 1, 10000,
              read_only=True),
    ParamSpec('base.pose_covariance_diagonal', 'double_array',
              [1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2],
              'base: odom pose covariance diagonal (x, y, z, roll, pitch, yaw)', read_only=True),
    ParamSpec('base.twist_covariance_diagonal', 'double_array',
              [1e-3, 1e-3, 1e6, 1e6, 1e6, 1e-2],
              'base: odom twist covariance diagonal (x, y, z, roll, pitch, yaw)',
              read_only=True),
    ParamSpec('base.physics_rate', 'double', 200.0,
              'base: physics and odometry sub-steps are at most 1 / physics_rate (Hz)', 1.0,
              100000.0, read_only=True),
    ParamSpec('base.odom_rate', 'double', 50.0, 'base: odom publishing rate (Hz)', 0.1,
              10000.0, read_only=True),
    ParamSpec('base.cmd_timeout', 'double', 0.5,
              'base: a command holds this long after its stamp (s), then the base stops; '
              'older TwistStamped are ignored', 1e-3, 1e3, read_only=True),
    ParamSpec('base.publish_odom', 'bool', True,
              'base: publish odom (set false at run time to cut the odometry)'),
    ParamSpec('base.publish_ground_truth', 'bool', True,
              'base: publish the true pose and twist on base/ground_truth'),
    # --- end of diff_drive_base ---------------------------------------------------------------
]

PARAMETERS: dict[str, ParamSpec] = {spec.name: spec for spec in _SPECS}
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

    def bounds(self, *, q1_factor: float = 2.0) -> BoundReport:
        """Return the Sec. 3.2.4 bounds for this scenario's gains and envelope."""
        return compute_bounds(self.gains, self.envelope, q1_factor=q1_factor)


# ---------------------------------------------------------------------------------------
# Type checking of single values, shared by files and ROS parameters.

def check_value(spec: ParamSpec, value: Any, where: str) -> Any:
    """Return value if it has the spec's type and range, else raise ScenarioError."""
    def fail(problem: str) -> ScenarioError:
        return ScenarioError(f'{where}: {spec.name}: {problem}')

    if spec.type == 'double':
        if isinstance(value, bool) or not isinstance(value, float):
            hint = f' (write {value}.0: ROS 2 parameters are typed)' \
                if isinstance(value, int) and not isinstance(value, bool) else ''
            raise fail(f'expected a float, got {type(value).__name__} {value!r}{hint}')
        if math.isnan(value) or (math.isinf(value) and spec.high != INF):
            raise fail(f'must be finite, got {value!r}')
        if not spec.low <= value <= spec.high:
            raise fail(f'{value!r} is outside [{spec.low:g}, {spec.high:g}]')
    elif spec.type == 'integer':
        if isinstance(value, bool) or not isinstance(value, int):
            raise fail(f'expected an integer, got {type(value).__name__} {value!r}')
        if not spec.low <= value <= spec.high:
            raise fail(f'{value!r} is outside [{spec.low:g}, {spec.high:g}]')
    elif spec.type == 'bool':
        if not isinstance(value, bool):
            raise fail(f'expected true or false, got {type(value).__name__} {value!r}')
    elif spec.type == 'string':
        if not isinstance(value, str):
            raise fail(f'expected a string, got {type(value).__name__} {value!r}')
        if spec.choices and value not in spec.choices:
            raise fail(f'{value!r} is not one of {", ".join(spec.choices)}')
    elif spec.type == 'double_array':
        if not isinstance(value, (list, tuple)) or not value:
            raise fail(f'expected a non-empty list of floats, got {value!r}')
        for item in value:
            if isinstance(item, bool) or not isinstance(item, float) or not math.isfinite(item):
                raise fail(f'every item must be a finite float (write 1.0, not 1), got {item!r}')
        value = list(value)
    elif spec.type == 'string_array':
        if not isinstance(value, (list, tuple)) or not all(isinstance(i, str) for i in value):
            raise fail(f'expected a list of strings, got {value!r}')
        value = list(value)
    else:  # pragma: no cover - a bad schema entry is a programming error
        raise AssertionError(spec.type)
    return value


# ---------------------------------------------------------------------------------------
# Parameter files.

def _flatten(tree: Mapping[str, Any], prefix: str, where: str) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        if not isinstance(key, str):
            raise ScenarioError(f'{where}: key {key!r} under {prefix or "ros__parameters"} '
                                'is not a string')
        name = f'{prefix}.{key}' if prefix else key
        if isinstance(value, Mapping):
            flat.update(_flatten(value, name, where))
        else:
            flat[name] = value
    return flat


def load_parameter_file(path: str | Path) -> dict[str, dict[str, Any]]:
    """Read a ROS 2 parameter file into {section: {dotted name: value}}; check every key."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as exc:
        raise ScenarioError(f'{path}: cannot read the scenario file: {exc.strerror}') from exc
    try:
        tree = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, 'problem_mark', None)
        at = f' at line {mark.line + 1}, column {mark.column + 1}' if mark else ''
        problem = getattr(exc, 'problem', None) or str(exc)
        raise ScenarioError(f'{path}: not valid YAML{at}: {problem}') from None
    if not isinstance(tree, Mapping) or not tree:
        raise ScenarioError(
            f'{path}: a scenario is a ROS 2 parameter file: a mapping of node names '
            '(or /**) to {ros__parameters: {...}}')
    sections: dict[str, dict[str, Any]] = {}
    for section, body in tree.items():
        if section != '/**' and str(section).lstrip('/') not in NODE_NAMES:
            raise ScenarioError(
                f'{path}: unknown section {section!r}; use /** or one of {", ".join(NODE_NAMES)}')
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
        sections[str(section).lstrip('/') if section != '/**' else '/**'] = flat
    return sections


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
        if section == '/**':
            continue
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
    """Where shipped scenarios live: the source tree, then share/ of each ament prefix."""
    folders = [Path(__file__).resolve().parents[2] / 'config']
    for prefix in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep):
        if prefix:
            folders.append(Path(prefix) / 'share' / 'unicycle_tracking' / 'config')
    return [folder for folder in folders if folder.is_dir()]


def load_scenario(name_or_path: str | Path, **overrides: Any) -> Scenario:
    """Load a scenario by shipped name or path; overrides replace flat parameters by name.

    Overrides use the dotted names with '.' written as '__' (e.g. gains__k_e=0.4) or are
    given through a dict: load_scenario(path, **{'gains.k_e': 0.4}).
    """
    path = resolve_scenario_path(name_or_path)
    merged = merge_sections(load_parameter_file(path), str(path))
    for key, value in overrides.items():
        name = key.replace('__', '.')
        spec = PARAMETERS.get(name)
        if spec is None:
            raise ScenarioError(f'override: unknown parameter {name!r}' + _suggest(name))
        merged[name] = check_value(spec, value, 'override')
    return scenario_from_params(merged, source=str(path), base_dir=path.parent)


# ---------------------------------------------------------------------------------------
# From flat parameters to objects (used for files and for ROS parameters alike).

def _get(params: Mapping[str, Any], name: str) -> Any:
    value = params.get(name)
    return PARAMETERS[name].default if value is None else value


def _series(params: Mapping[str, Any], prefix: str, where: str) -> TimeSeries:
    def arr(key: str) -> list[float] | None:
        value = params.get(f'{prefix}.{key}')
        return None if value is None else list(value)

    sinusoids = tuple(Sinusoid(*row) for row in _columns(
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
                                 g('profile.y0'), g('profile.theta0'))
        if kind == 'terms':
            return TermsProfile(
                _series(params, 'profile.v_r', where), _series(params, 'profile.omega_r', where),
                g('profile.x0'), g('profile.y0'), g('profile.theta0'))
        if kind == 'figure_eight':
            return FigureEight(g('profile.a'), g('profile.b'), g('profile.period'),
                               g('profile.cx'), g('profile.cy'))
        text = g('profile.path')
        if not text.strip():  # checked before Path(), which turns '' into '.'
            raise ScenarioError(f'{where}: profile.path is required for profile.type file')
        path = Path(text)
        if not path.is_absolute() and base_dir is not None:
            path = base_dir / path
        return TrajectoryFile.from_csv(str(path))
    except ScenarioError:
        raise
    except CoreError as exc:
        raise ScenarioError(f'{where}: profile: {exc}') from None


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
        if g('envelope.from_profile'):
            horizon = duration
            if isinstance(profile, TrajectoryFile):
                if duration > profile.t_end + 1e-9:
                    raise ScenarioError(
                        f'{source}: duration ({duration} s) is longer than the trajectory file '
                        f'({profile.t_end:g} s)')
            envelope = profile.envelope(horizon)
        else:
            envelope = Envelope(g('envelope.v_r_min'), g('envelope.v_r_max'),
                                g('envelope.omega_r_max'))
    except ScenarioError:
        raise
    except CoreError as exc:
        raise ScenarioError(f'{source}: {exc}') from None
    start = StartPose(g('start.x'), g('start.y'), g('start.theta'))
    return Scenario(
        name=g('scenario'), dt=dt, duration=duration, profile=profile, start=start,
        gains=gains, envelope=envelope, source=source, params=dict(params))
