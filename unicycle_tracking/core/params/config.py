"""One frozen, validated configuration per node, built from the parameter schema.

Each field of a node's configuration names its parameter in core.params.schema.PARAMETERS
(`param('lockstep_retry')`), and takes its default from there: the schema is the one place
where defaults live. `from_params` fills the fields from flat parameters (a scenario file's,
or a node's ROS parameters as ros.parameters.parameter_values reads them, which leaves out
values equal to their default) and uses the schema default for whatever is not given; every
value is checked against the schema (type, range, choices) in `__post_init__`.

The recorder's parameters (topics, extra_topics, bag_path, flush_interval) are its own (the
schema lists topics, extra_topics and flush_interval only so that files can set them):
RecorderConfig holds and checks them the same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
import math
from typing import Any, Mapping, Self

from ..controller.ending import EndConfig
from ..errors import ConfigError
from ..law.alpha_dot import AlphaDotConfig
from ..law.slip import SlipConfig
from ..limits import CommandLimits
from ..sim.diffdrive import DiffDriveConfig, OdomSchedule
from ..sim.pure import StartPose
from .schema import (
    ENVELOPE_PARAMETERS, GAIN_PARAMETERS, PARAMETERS, PROFILE_PARAMETERS, check_value)

__all__ = [
    'BaseConfig',
    'ControllerConfig',
    'NodeConfig',
    'PlantConfig',
    'RECORDER_TOPICS',
    'RecorderConfig',
    'node_parameters',
    'ReferenceConfig',
    'param',
]


def param(name: str) -> Any:
    """Return a dataclass field for the schema parameter name, with the schema's default.

    Arrays are tuples (frozen); an array without a default is the empty tuple (unset).
    """
    spec = PARAMETERS[name]
    default = spec.default
    if spec.type.endswith('_array'):
        default = () if default is None else tuple(default)
    return field(default=default, metadata={'param': name})


@dataclass(frozen=True)
class NodeConfig:
    """Base of the node configurations: every field with a `param` is a schema parameter."""

    def __post_init__(self) -> None:
        where = type(self).__name__
        for item in fields(self):
            name = item.metadata.get('param')
            if name is None:
                continue
            value = getattr(self, item.name)
            spec = PARAMETERS[name]
            if spec.type.endswith('_array'):
                value = tuple(value)
                object.__setattr__(self, item.name, value)
                if value:
                    check_value(spec, list(value), where)
            else:
                check_value(spec, value, where)

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        """Return the schema parameters of the fields, in field order."""
        return tuple(item.metadata['param'] for item in fields(cls) if 'param' in item.metadata)

    @classmethod
    def from_params(cls, params: Mapping[str, Any], *, where: str = '<parameters>') -> Self:
        """Build from flat parameters by schema name; missing or unset ones take the default.

        Raises ScenarioError (naming where and the parameter) for a bad value.
        """
        values: dict[str, Any] = {}
        for item in fields(cls):
            name = item.metadata.get('param')
            if name is None or params.get(name) is None:
                continue
            value = check_value(PARAMETERS[name], params[name], where)
            values[item.name] = tuple(value) if isinstance(value, list) else value
        return cls(**values)


@dataclass(frozen=True)
class PlantConfig(NodeConfig):
    """kinematic_plant: the run's timing, the start pose, the command path and lockstep."""

    dt: float = param('dt')
    duration: float = param('duration')
    start_x: float = param('start.x')
    start_y: float = param('start.y')
    start_theta: float = param('start.theta')
    mode: str = param('mode')
    plant_rate: float = param('plant_rate')
    cmd_timeout: float = param('cmd_timeout')
    cmd_vel_type: str = param('cmd_vel_type')
    odom_frame_id: str = param('odom_frame_id')
    base_frame_id: str = param('base_frame_id')
    lockstep_retry: float = param('lockstep_retry')
    wait_for_peers: bool = param('wait_for_peers')
    wait_for_nodes: tuple[str, ...] = param('wait_for_nodes')

    @property
    def start(self) -> StartPose:
        """The robot's pose at t = 0."""
        return StartPose(self.start_x, self.start_y, self.start_theta)

    @property
    def stamped(self) -> bool:
        """Whether cmd_vel is geometry_msgs/TwistStamped (else Twist)."""
        return self.cmd_vel_type == 'twist_stamped'


@dataclass(frozen=True)
class ReferenceConfig(NodeConfig):
    """reference_generator (the profile is built by core.params.scenario.profile_from_params)."""

    mode: str = param('mode')
    duration: float = param('duration')
    odom_frame_id: str = param('odom_frame_id')
    reference_rate: float = param('reference_rate')
    start_with: str = param('start_with')
    # Trajectories received at run time (core.trajectory.timeline): the untimed Path's timing, and
    # the gains and reading of the bounds for the start-jump warning.
    trajectory_initial: str = param('trajectory.initial')
    trajectory_v_max: float = param('trajectory.v_max')
    trajectory_accel_max: float = param('trajectory.accel_max')
    trajectory_v_min: float = param('trajectory.v_min')
    trajectory_blend_time: float = param('trajectory.blend_time')
    trajectory_max_start_error: float = param('trajectory.max_start_error')
    trajectory_retime: bool = param('trajectory.retime')
    goal_tolerance_xy: float = param('goal_tolerance.xy')
    goal_tolerance_yaw: float = param('goal_tolerance.yaw')
    goal_time_tolerance: float = param('goal_time_tolerance')
    # A received trajectory's reference must fit the limits the controller applies.
    v_max: float = param('limits.v_max')
    omega_max: float = param('limits.omega_max')
    accel_max: float = param('limits.accel_max')
    alpha_max: float = param('limits.alpha_max')
    k_e: float = param('gains.k_e')
    k_mu: float = param('gains.k_mu')
    q1_factor: float = param('monitor.q1_factor')

    @property
    def limits(self) -> CommandLimits:
        """The limits a received trajectory's reference must fit (limits.*)."""
        return CommandLimits(self.v_max, self.omega_max, self.accel_max, self.alpha_max)


@dataclass(frozen=True)
class ControllerConfig(NodeConfig):
    """tracking_controller (besides gains and envelope, from core.params.scenario.Scenario)."""

    mode: str = param('mode')
    cmd_vel_type: str = param('cmd_vel_type')
    base_frame_id: str = param('base_frame_id')
    control_trigger: str = param('control_trigger')
    control_rate: float = param('control_rate')
    odom_timeout: float = param('odom_timeout')
    autostart: bool = param('autostart')
    anchor_to_robot: bool = param('anchor_to_robot')
    publish_state: bool = param('publish_state')
    publish_state_every: int = param('publish_state_every')
    q1_factor: float = param('monitor.q1_factor')
    v_max: float = param('limits.v_max')
    omega_max: float = param('limits.omega_max')
    accel_max: float = param('limits.accel_max')
    alpha_max: float = param('limits.alpha_max')
    alpha_dot: str = param('alpha_dot')
    alpha_dot_time_constant: float = param('alpha_dot_time_constant')
    alpha_dot_max_gap: float = param('alpha_dot_max_gap')
    omega_scale: float = param('omega_scale')
    slip_compensation: str = param('slip_compensation')
    slip_window: float = param('slip_window')
    slip_icr_max: float = param('slip_icr_max')
    odom_reset_distance: float = param('odom_reset_distance')
    end_behavior: str = param('end_behavior')
    end_hold_time: float = param('end_hold_time')
    end_zero_time: float = param('end_zero_time')
    end_yaw_tolerance: float = param('end_yaw_tolerance')
    trajectory_v_min: float = param('trajectory.v_min')
    reference_timeout: float = param('reference_timeout')

    @property
    def stamped(self) -> bool:
        """Whether cmd_vel is geometry_msgs/TwistStamped (else Twist)."""
        return self.cmd_vel_type == 'twist_stamped'

    @property
    def end(self) -> EndConfig:
        """The end-of-trajectory behaviour (core.controller.ending)."""
        return EndConfig(self.end_behavior, self.end_hold_time, self.end_zero_time,
                         self.end_yaw_tolerance)

    @property
    def limits(self) -> CommandLimits:
        """The command limits applied after the law."""
        return CommandLimits(self.v_max, self.omega_max, self.accel_max, self.alpha_max)

    @property
    def alpha_dot_config(self) -> AlphaDotConfig:
        """How the controller takes alpha' (analytic or measured, and the filter's settings)."""
        return AlphaDotConfig(self.alpha_dot, self.alpha_dot_time_constant,
                              self.alpha_dot_max_gap)

    @property
    def slip_config(self) -> SlipConfig:
        """The slip compensation (none or icr, and the estimator's settings)."""
        return SlipConfig(self.slip_compensation, self.slip_window, self.slip_icr_max)


@dataclass(frozen=True)
class BaseConfig(NodeConfig):
    """diff_drive_base: the start pose, the command path and the base's physics (base.*)."""

    start_x: float = param('start.x')
    start_y: float = param('start.y')
    start_theta: float = param('start.theta')
    mode: str = param('mode')
    cmd_vel_type: str = param('cmd_vel_type')
    odom_frame_id: str = param('odom_frame_id')
    base_frame_id: str = param('base_frame_id')
    wheel_radius: float = param('base.wheel_radius')
    wheel_separation: float = param('base.wheel_separation')
    wheel_speed_max: float = param('base.wheel_speed_max')
    motor_time_constant: float = param('base.motor_time_constant')
    ticks_per_rev: int = param('base.encoder_ticks')
    encoder_noise: float = param('base.encoder_noise')
    seed: int = param('base.seed')
    velocity_window: int = param('base.velocity_window')
    pose_covariance_diagonal: tuple[float, ...] = param('base.pose_covariance_diagonal')
    twist_covariance_diagonal: tuple[float, ...] = param('base.twist_covariance_diagonal')
    physics_rate: float = param('base.physics_rate')
    odom_rate: float = param('base.odom_rate')
    cmd_timeout: float = param('base.cmd_timeout')
    publish_odom: bool = param('base.publish_odom')
    publish_ground_truth: bool = param('base.publish_ground_truth')
    yaw_efficiency: float = param('base.yaw_efficiency')
    lateral_slip: float = param('base.lateral_slip')
    odom_source: str = param('base.odom_source')
    linear_speed_max: float = param('base.linear_speed_max')
    angular_speed_max: float = param('base.angular_speed_max')
    linear_accel_max: float = param('base.linear_accel_max')
    angular_accel_max: float = param('base.angular_accel_max')
    odom_jitter: float = param('base.odom_jitter')
    odom_gap_rate: float = param('base.odom_gap_rate')
    odom_gap_max: float = param('base.odom_gap_max')

    @property
    def stamped(self) -> bool:
        """Whether cmd_vel is geometry_msgs/TwistStamped (else Twist)."""
        return self.cmd_vel_type == 'twist_stamped'

    def model(self) -> DiffDriveConfig:
        """Return the physics configuration of core.sim.diffdrive (raises ConfigError)."""
        return DiffDriveConfig(
            wheel_radius=self.wheel_radius, wheel_separation=self.wheel_separation,
            wheel_speed_max=self.wheel_speed_max, motor_time_constant=self.motor_time_constant,
            ticks_per_rev=self.ticks_per_rev, encoder_noise=self.encoder_noise, seed=self.seed,
            velocity_window=self.velocity_window,
            pose_covariance_diagonal=self.pose_covariance_diagonal,
            twist_covariance_diagonal=self.twist_covariance_diagonal,
            yaw_efficiency=self.yaw_efficiency, lateral_slip=self.lateral_slip,
            odom_source=self.odom_source, linear_speed_max=self.linear_speed_max,
            angular_speed_max=self.angular_speed_max, linear_accel_max=self.linear_accel_max,
            angular_accel_max=self.angular_accel_max)

    def schedule(self) -> OdomSchedule:
        """Return the odometry clock: odom_rate, jitter and gaps, seeded (raises ConfigError)."""
        return OdomSchedule(self.odom_rate, self.odom_jitter, self.odom_gap_rate,
                            self.odom_gap_max, self.seed)


# The stack's topics, recorded by default (relative names resolve in the node's namespace).
RECORDER_TOPICS: tuple[str, ...] = (
    'reference', 'reference/accel', 'odom', 'cmd_vel', '/clock', '/diagnostics',
    'tracking/state', 'tracking/error', 'reference_path', 'reference_trajectory',
    'reference_trajectory/path', 'reference_trajectory/status',
)
# `topics: ['all']` records every (non-hidden) topic.
ALL_TOPICS = 'all'


@dataclass(frozen=True)
class RecorderConfig:
    """recorder: the topics (or ['all']), the bag directory (required), the flush interval.

    flush_interval's default is bag.writer.DEFAULT_FLUSH_INTERVAL (the core does not import
    the bag package; a test keeps the two equal).
    """

    bag_path: str
    topics: tuple[str, ...] = RECORDER_TOPICS
    flush_interval: float = 0.25
    extra_topics: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        topics = self.topics
        if not isinstance(topics, (list, tuple)) or not topics \
                or not all(isinstance(t, str) and t for t in topics):
            raise ConfigError(
                f'parameter topics must be a non-empty list of topic names, got {topics!r}')
        object.__setattr__(self, 'topics', tuple(topics))
        if ALL_TOPICS in topics and tuple(topics) != (ALL_TOPICS,):
            raise ConfigError(f"parameter topics: use ['{ALL_TOPICS}'] alone, "
                              f'got {list(topics)!r}')
        extra = self.extra_topics
        if not isinstance(extra, (list, tuple)) or \
                not all(isinstance(t, str) and t and t != ALL_TOPICS for t in extra):
            raise ConfigError('parameter extra_topics must be a list of topic names, '
                              f'got {list(extra)!r}')
        object.__setattr__(self, 'extra_topics', tuple(extra))
        if not isinstance(self.bag_path, str) or not self.bag_path.strip():
            raise ConfigError('parameter bag_path is required (a new or empty directory)')
        flush = self.flush_interval
        if isinstance(flush, int) and not isinstance(flush, bool):
            flush = float(flush)
            object.__setattr__(self, 'flush_interval', flush)
        if not isinstance(flush, float) or not math.isfinite(flush) or not 0.0 <= flush <= 60.0:
            raise ConfigError(f'parameter flush_interval must be in [0, 60] s, got {flush!r}')

    @property
    def recorded(self) -> tuple[str, ...]:
        """The topics to record: topics, then the extra_topics not among them."""
        if self.record_all:
            return self.topics
        return self.topics + tuple(t for t in self.extra_topics if t not in self.topics)

    @property
    def record_all(self) -> bool:
        """Whether every topic is recorded."""
        return self.topics == (ALL_TOPICS,)


def node_parameters() -> dict[str, tuple[str, ...]]:
    """Return the parameters each node declares, in order: what its section of a file can hold.

    A node reads its own section and /** only, and ignores keys it does not declare; so a key
    in another node's section (gains under kinematic_plant) would change nothing in a run,
    while the offline tools, which merge the sections, would use it. The loader refuses it
    (core.params.scenario.load_parameter_file). Each node declares its entry (PARAMETERS) from this
    table; all are schema parameters but the recorder's bag_path, which a file cannot set.
    """
    def ordered(*names: str) -> tuple[str, ...]:
        return tuple(dict.fromkeys(names))

    return {
        'reference_generator': ordered(*PROFILE_PARAMETERS, *ReferenceConfig.parameter_names()),
        'kinematic_plant': PlantConfig.parameter_names(),
        'tracking_controller': ordered(*PROFILE_PARAMETERS, 'law', *GAIN_PARAMETERS,
                                       *ENVELOPE_PARAMETERS, *ControllerConfig.parameter_names()),
        'diff_drive_base': BaseConfig.parameter_names(),
        'recorder': tuple(item.name for item in fields(RecorderConfig)),
    }
