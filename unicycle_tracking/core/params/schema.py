"""The parameter schema: every parameter's type, default, range and description, once.

Every key of a scenario file, and every ROS parameter of the nodes but the recorder's
bag_path, is declared here: the nodes build their ROS parameter descriptors from PARAMETERS
(ros.parameters), core.params.config builds each node's configuration from it and says which node
reads which parameter (node_parameters), core.params.scenario validates files against it, and
config/README.md's tables are generated from it (tools/param_tables.py). check_value checks
one value against its entry, for files and ROS parameters alike.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Any

from ..errors import ScenarioError
from ..filenames import plain_name_problem
from ..law.bounds import DEFAULT_Q1_FACTOR
from ..law.registry import LAW_NAMES, LAWS

__all__ = [
    'DISTANCE_MAX',
    'DISTANCE_REASON',
    'ENVELOPE_PARAMETERS',
    'FREQUENCY_MAX',
    'FREQUENCY_REASON',
    'GAIN_MAX',
    'GAIN_PARAMETERS',
    'GAIN_REASON',
    'GROUPS',
    'NODE_NAMES',
    'PARAMETERS',
    'PROFILE_PARAMETERS',
    'PROFILE_TYPES',
    'ParamSpec',
    'SPEED_MAX',
    'SPEED_REASON',
    'TERM_MAX',
    'TERM_REASON',
    'TURN_RATE_MAX',
    'TURN_RATE_REASON',
    'check_value',
]

NODE_NAMES = (
    'reference_generator', 'kinematic_plant', 'tracking_controller', 'recorder',
    'diff_drive_base')
PROFILE_TYPES = ('constant_twist', 'terms', 'figure_eight', 'file')
INF = math.inf

# Physical plausibility limits of a ground robot and its references, each with its reason:
# a value past them is a typo or a unit error, and numbers that large lose the run to
# overflow (NaN metrics) rather than say anything about tracking.
GAIN_MAX = 1e3
GAIN_REASON = ('a gain above 1e3 1/s asks for a response faster than 1 ms, the fastest loop '
               'a ROS 2 controller runs')
SPEED_MAX = 100.0
SPEED_REASON = 'no wheeled ground robot drives faster than 100 m/s (360 km/h)'
TURN_RATE_MAX = 100.0
TURN_RATE_REASON = 'no ground robot turns faster than 100 rad/s (16 turns a second)'
FREQUENCY_MAX = 1e3
FREQUENCY_REASON = ('a reference term faster than 1e3 rad/s changes within one step of the '
                    'fastest control loop (1 ms): it can be neither sampled nor tracked')
DISTANCE_MAX = 1e6
DISTANCE_REASON = 'an odom frame is local: 1000 km is past any run of a ground robot'
TERM_MAX = 1e3
TERM_REASON = 'a term of v_r or omega_r past 1e3 exceeds any speed or turn rate of a robot'


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: name, type ('double', 'integer', 'bool', 'string', 'double_array').

    A double is finite unless `unlimited`: then inf means "no limit" (limits.*).
    """

    name: str
    type: str
    default: Any
    description: str
    low: float = -INF
    high: float = INF
    read_only: bool = False
    choices: tuple[str, ...] = ()
    unlimited: bool = False
    # A string that becomes part of file names (CSVs, bags): it must be a plain file name.
    file_name: bool = False
    # Why the range is what it is, when it is a physical plausibility limit (in the error).
    reason: str = ''


def _terms(prefix: str, what: str) -> list[ParamSpec]:
    return [
        ParamSpec(f'{prefix}.constant', 'double', 0.0, f'{what}: constant term', -TERM_MAX,
                  TERM_MAX, reason=TERM_REASON),
        ParamSpec(f'{prefix}.sin_amplitude', 'double_array', None,
                  f'{what}: sinusoid amplitudes A_i of A_i sin(f_i t + phi_i)', -TERM_MAX,
                  TERM_MAX, reason=TERM_REASON),
        ParamSpec(f'{prefix}.sin_frequency', 'double_array', None,
                  f'{what}: sinusoid angular frequencies f_i (rad/s)', -FREQUENCY_MAX,
                  FREQUENCY_MAX, reason=FREQUENCY_REASON),
        ParamSpec(f'{prefix}.sin_phase', 'double_array', None,
                  f'{what}: sinusoid phases phi_i (rad); zeros when omitted'),
        ParamSpec(f'{prefix}.rational_a', 'double_array', None,
                  f'{what}: a_i of rational terms a_i + b_i / (t + c_i); zeros when omitted',
                  -TERM_MAX, TERM_MAX, reason=TERM_REASON),
        ParamSpec(f'{prefix}.rational_b', 'double_array', None, f'{what}: b_i of rational terms'),
        ParamSpec(f'{prefix}.rational_c', 'double_array', None,
                  f'{what}: c_i > 0 of rational terms'),
    ]


# The schema in groups, in order; each group is one table in config/README.md.
_RUN: list[ParamSpec] = [
    ParamSpec('scenario', 'string', 'custom',
              'name of the scenario; it names the CSVs and bags, so it must be a plain file '
              'name (no /, not .., no control characters)', read_only=True, file_name=True),
    ParamSpec('dt', 'double', 0.01, 'control period and lockstep step (s)', 1e-5, 1.0,
              read_only=True),
    ParamSpec('duration', 'double', 20.0, 'length of the run (s)', 1e-3, 1e6, read_only=True),
    ParamSpec('profile.type', 'string', 'constant_twist', 'reference profile type',
              read_only=True, choices=PROFILE_TYPES),
    ParamSpec('profile.x0', 'double', 0.0, 'reference x at t = 0 (m), odom frame',
              -DISTANCE_MAX, DISTANCE_MAX, read_only=True, reason=DISTANCE_REASON),
    ParamSpec('profile.y0', 'double', 0.0, 'reference y at t = 0 (m), odom frame',
              -DISTANCE_MAX, DISTANCE_MAX, read_only=True, reason=DISTANCE_REASON),
    ParamSpec('profile.theta0', 'double', 0.0, 'reference heading at t = 0 (rad)',
              read_only=True),
    ParamSpec('profile.v', 'double', 1.0, 'constant_twist: v_r (m/s), > 0', -SPEED_MAX,
              SPEED_MAX, read_only=True, reason=SPEED_REASON),
    ParamSpec('profile.omega', 'double', 0.0, 'constant_twist: omega_r (rad/s)', -TURN_RATE_MAX,
              TURN_RATE_MAX, read_only=True, reason=TURN_RATE_REASON),
    *_terms('profile.v_r', 'terms: v_r(t) (m/s)'),
    *_terms('profile.omega_r', 'terms: omega_r(t) (rad/s)'),
    ParamSpec('profile.a', 'double', 2.0, 'figure_eight: x half-width a (m)', -DISTANCE_MAX,
              DISTANCE_MAX, read_only=True, reason=DISTANCE_REASON),
    ParamSpec('profile.b', 'double', 1.0, 'figure_eight: y half-height b (m)', -DISTANCE_MAX,
              DISTANCE_MAX, read_only=True, reason=DISTANCE_REASON),
    ParamSpec('profile.period', 'double', 30.0,
              'figure_eight: period (s); its speed and turn rate are checked too', 1e-3, 1e9,
              read_only=True, reason='a figure eight in under 1 ms is no reference'),
    ParamSpec('profile.cx', 'double', 0.0, 'figure_eight: centre x (m)', -DISTANCE_MAX,
              DISTANCE_MAX, read_only=True, reason=DISTANCE_REASON),
    ParamSpec('profile.cy', 'double', 0.0, 'figure_eight: centre y (m)', -DISTANCE_MAX,
              DISTANCE_MAX, read_only=True, reason=DISTANCE_REASON),
    ParamSpec('profile.path', 'string', '',
              'file: CSV with t,x,y,theta[,v,omega]; relative to the scenario file',
              read_only=True),
]

_START: list[ParamSpec] = [
    ParamSpec('start.x', 'double', 0.0, 'robot x at t = 0 (m), odom frame',
              -DISTANCE_MAX, DISTANCE_MAX, read_only=True, reason=DISTANCE_REASON),
    ParamSpec('start.y', 'double', 0.0, 'robot y at t = 0 (m), odom frame',
              -DISTANCE_MAX, DISTANCE_MAX, read_only=True, reason=DISTANCE_REASON),
    ParamSpec('start.theta', 'double', 0.0, 'robot heading at t = 0 (rad); wrapped to (-pi, pi]',
              read_only=True),
]

_LAW: list[ParamSpec] = [
    ParamSpec('law', 'string', 'cascade',
              'tracking law: cascade (the paper), kanayama (Kanayama et al. 1990) or '
              'linear_cascade (Panteley et al. 1998); the bounds apply to cascade only',
              read_only=True, choices=LAW_NAMES),
    ParamSpec('gains.k_e', 'double', 0.5, 'position-error gain k_e (1/s), > 0', 0.0, GAIN_MAX,
              reason=GAIN_REASON),
    ParamSpec('gains.k_mu', 'double', 3.3, 'orientation gain k_mu (1/s), > 0', 0.0, GAIN_MAX,
              reason=GAIN_REASON),
    # The baselines' gains. Their default is a value the law refuses (0, or -1 for c3), which
    # stands for "matched to k_e" (laws.matched_gains): typed, so `ros2 param dump` works.
    ParamSpec('gains.k_x', 'double', 0.0,
              'kanayama: k_x (1/s), > 0; 0 (default): matched to k_e (k_x = k_e)', 0.0,
              GAIN_MAX, reason=GAIN_REASON),
    ParamSpec('gains.k_y', 'double', 0.0,
              'kanayama: k_y (1/m^2), > 0; 0 (default): matched (k_e^2 / v_r,max^2)', 0.0,
              1e6, reason='k_y = k_e^2 / v_r^2 past 1e6 1/m^2 needs a gain past 1e3 1/s at '
                          '1 m/s: see the gains'),
    ParamSpec('gains.k_theta', 'double', 0.0,
              'kanayama: k_theta (1/m), > 0; 0 (default): matched (2 k_e / v_r,max)', 0.0,
              GAIN_MAX, reason=GAIN_REASON),
    ParamSpec('gains.c1', 'double', 0.0,
              'linear_cascade: c1 (1/s), > 0; 0 (default): matched (c1 = k_mu)', 0.0,
              GAIN_MAX, reason=GAIN_REASON),
    ParamSpec('gains.c2', 'double', 0.0,
              'linear_cascade: c2 (1/s), > 0; 0 (default): matched (c2 = 2 k_e)', 0.0,
              GAIN_MAX, reason=GAIN_REASON),
    ParamSpec('gains.c3', 'double', -1.0,
              'linear_cascade: c3, > -1; -1 (default): matched (max(0, k_e^2 / '
              'omega_r,max^2 - 1))', -1.0, 1e6,
              reason='c3 scales k_e^2 / omega_r^2: past 1e6 it is a unit error'),
]

_ENVELOPE: list[ParamSpec] = [
    ParamSpec('envelope.from_profile', 'bool', True,
              'take (v_r_min, v_r_max, omega_r_max) from the profile over the duration'),
    ParamSpec('envelope.v_r_min', 'double', 1.0, 'envelope override: v_r_min (m/s)', 0.0,
              SPEED_MAX, reason=SPEED_REASON),
    ParamSpec('envelope.v_r_max', 'double', 1.0, 'envelope override: v_r_max (m/s)', 0.0,
              SPEED_MAX, reason=SPEED_REASON),
    ParamSpec('envelope.omega_r_max', 'double', 0.0, 'envelope override: max |omega_r| (rad/s)',
              0.0, TURN_RATE_MAX, reason=TURN_RATE_REASON),
]

# How the nodes run. (Declared here too, so that files are checked against one table.)
_NODES: list[ParamSpec] = [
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
              'realtime: the reference starts (t = 0) when this lifecycle node is active (a '
              "relative name resolves in the generator's namespace); '' starts it when "
              'reference has a subscriber', read_only=True),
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
    ParamSpec('publish_state_every', 'integer', 1,
              'publish the state topics with every N-th command only (1: with every one, so '
              'that bags are complete)', 1, 1e6, read_only=True),
]

_CONTROLLER: list[ParamSpec] = [
    ParamSpec('monitor.q1_factor', 'double', DEFAULT_Q1_FACTOR,
              'q1 = q1_factor v_r_max in (55): 1 reproduces the printed bounds, 2 the proof',
              0.1, 10.0, read_only=True),
    ParamSpec('limits.v_max', 'double', INF, 'limit on |v| after the law (m/s; inf = none)',
              0.0, INF, unlimited=True),
    ParamSpec('limits.omega_max', 'double', INF, 'limit on |omega| (rad/s; inf = none)', 0.0, INF,
              unlimited=True),
    ParamSpec('limits.accel_max', 'double', INF, 'limit on |dv/dt| (m/s^2; inf = none)', 0.0, INF,
              unlimited=True),
    ParamSpec('limits.alpha_max', 'double', INF, 'limit on |domega/dt| (rad/s^2; inf = none)',
              0.0, INF, unlimited=True),
    ParamSpec('alpha_dot', 'string', 'analytic',
              "alpha' in (23): analytic (the paper's, along the no-slip unicycle) or measured "
              '(a filtered derivative of alpha over the odometry stamps)', read_only=True,
              choices=('analytic', 'measured')),
    ParamSpec('alpha_dot_time_constant', 'double', 0.04,
              "alpha_dot measured: time constant of the derivative's low-pass (s; 0 = plain "
              'finite difference)', 0.0, 10.0, read_only=True),
    ParamSpec('alpha_dot_max_gap', 'double', 0.1,
              'alpha_dot measured: a longer odometry stamp interval (s) restarts the filter '
              "at the analytic alpha'", 1e-3, 10.0, read_only=True),
    ParamSpec('omega_scale', 'double', 1.0,
              "commanded omega = the law's omega x omega_scale, before the limits: for a base "
              'that turns at 1 / omega_scale of its command (skid steer: effective track / '
              'the track its driver uses)', 0.1, 10.0, read_only=True),
    ParamSpec('slip_compensation', 'string', 'none',
              "none (the paper's law) or icr: estimate the base's centre of rotation from the "
              'odometry and steer for the lateral slip it causes (core/law/slip.py, skid steer; '
              'cascade law only)',
              read_only=True, choices=('none', 'icr')),
    ParamSpec('slip_window', 'double', 5.0,
              "slip_compensation icr: time constant of the estimate's forgetting (s)", 0.1,
              1e4, read_only=True),
    ParamSpec('slip_icr_max', 'double', 0.5,
              'slip_compensation icr: bound on the estimated |x_icr|, the centre of '
              "rotation's distance ahead of base_link (m)", 1e-3, 10.0, read_only=True),
    ParamSpec('odom_reset_distance', 'double', 1.0,
              'odometry that moves this much (m) more between two samples than the commands '
              'explain is a reset (a restarted base): one zero command and a WARN, and with '
              'anchor_to_robot the reference is anchored again; 0 turns the check off',
              0.0, 1e6, read_only=True),
]

# Trajectories received at run time (core/trajectory/timeline.py).
_TRAJECTORIES: list[ParamSpec] = [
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
              'the slowest reference speed (m/s; v_r > 0): an untimed nav_msgs/Path starts and '
              'ends at it, and the slower stretches of a received trajectory (a start or an '
              'end at rest) are played at it (core/trajectory/retime.py)', 1e-4, 1e3,
              read_only=True),
    ParamSpec('trajectory.blend_time', 'double', 1.0,
              'a trajectory that replaces the playing one is blended onto from the current '
              'reference over this long (s; 0: it jumps; core/trajectory/splice.py)', 0.0, 60.0,
              read_only=True),
    ParamSpec('trajectory.max_start_error', 'double', 1.0,
              "a trajectory whose start is farther than this from the robot's odometry is "
              'refused (m; inf: not checked)', 0.0, INF, read_only=True, unlimited=True),
    ParamSpec('trajectory.retime', 'bool', False,
              'a received trajectory that needs more than limits.* is played slower until it '
              'fits (uniform time scaling), instead of being refused', read_only=True),
    ParamSpec('goal_tolerance.xy', 'double', 0.05,
              "a trajectory succeeded when the robot's odometry comes within this distance of "
              'its final pose (m) within goal_time_tolerance after its end', 0.0, 1e3,
              read_only=True),
    ParamSpec('goal_tolerance.yaw', 'double', 0.1,
              '...and within this heading of its final pose (rad)', 0.0, math.pi,
              read_only=True),
    ParamSpec('goal_time_tolerance', 'double', 1.0,
              'how long after its end a trajectory may take to reach goal_tolerance (s), '
              'else it missed', 0.0, 1e3, read_only=True),
]

# The end of the trajectory (core/controller/ending.py).
_END: list[ParamSpec] = [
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
    ParamSpec('end_yaw_tolerance', 'double', 0.01,
              'end_behavior stop: at the end of a trajectory a robot off its final heading by '
              'more than this (rad) first turns in place towards it (at most end_hold_time); '
              '0: never', 0.0, math.pi, read_only=True),
    ParamSpec('end_zero_time', 'double', 1.0,
              'after the stop, zero is published this long (s), then the controller is silent',
              0.0, 1e6, read_only=True),
]

# The recorder (nodes/recorder.py declares these itself; listed so that files can set them).
_RECORDER: list[ParamSpec] = [
    ParamSpec('topics', 'string_array', None,
              "recorder: the topics to record (default: the stack's; ['all'] records every "
              'topic); this replaces the list, extra_topics adds to it', read_only=True),
    ParamSpec('extra_topics', 'string_array', None,
              "recorder: topics recorded besides `topics`, e.g. a base's ground truth, /tf or "
              '/imu (run --record-topic adds to them)', read_only=True),
    ParamSpec('flush_interval', 'double', 0.25,
              'recorder: seconds between flushes to disk (the most a killed recorder loses)',
              0.0, 60.0, read_only=True),
]

# diff_drive_base: the realistic base (core/sim/diffdrive.py; realtime only).
_BASE: list[ParamSpec] = [
    ParamSpec('base.wheel_radius', 'double', 0.05, 'base: wheel radius r (m)', 1e-4, 10.0,
              read_only=True),
    ParamSpec('base.wheel_separation', 'double', 0.3,
              'base: distance b between the wheel contact points (m)', 1e-3, 100.0,
              read_only=True),
    ParamSpec('base.wheel_speed_max', 'double', 50.0,
              'base: limit on each |wheel speed| (rad/s; inf = none); both wheels are scaled '
              'together, keeping the curvature', 1e-3, INF, read_only=True, unlimited=True),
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
    ParamSpec('base.yaw_efficiency', 'double', 1.0,
              "base, skid steer: the body turns at this fraction of the wheels' yaw rate "
              '(geometric / effective track; 1 = no scrub)', 1e-3, 1.0, read_only=True),
    ParamSpec('base.lateral_slip', 'double', 0.0,
              'base, skid steer: base_link slides sideways at -lateral_slip x omega (m; > 0: '
              'out of the turn, the centre of rotation this far ahead)', -10.0, 10.0,
              read_only=True),
    ParamSpec('base.odom_source', 'string', 'encoders',
              'base: odom dead-reckoned from the encoders, or the true pose and twist (an '
              'odometry that sees slip)', read_only=True, choices=('encoders', 'ground_truth')),
    ParamSpec('base.linear_speed_max', 'double', INF,
              'base: command path limit on |v| (m/s; inf = none), as diff_drive_controller',
              1e-3, INF, read_only=True, unlimited=True),
    ParamSpec('base.angular_speed_max', 'double', INF,
              'base: command path limit on |omega| (rad/s; inf = none)', 1e-3, INF,
              read_only=True, unlimited=True),
    ParamSpec('base.linear_accel_max', 'double', INF,
              'base: command path limit on |dv/dt| (m/s^2; inf = none)', 1e-3, INF,
              read_only=True, unlimited=True),
    ParamSpec('base.angular_accel_max', 'double', INF,
              'base: command path limit on |domega/dt| (rad/s^2; inf = none)', 1e-3, INF,
              read_only=True, unlimited=True),
    ParamSpec('base.odom_jitter', 'double', 0.0,
              'base: each odom interval is 1 / odom_rate +- up to this (s, uniform)', 0.0, 10.0,
              read_only=True),
    ParamSpec('base.odom_gap_rate', 'double', 0.0,
              'base: odometry gaps per second, on average (each up to odom_gap_max)', 0.0,
              10000.0, read_only=True),
    ParamSpec('base.odom_gap_max', 'double', 0.0, 'base: the longest odometry gap (s)', 0.0,
              100.0, read_only=True),
]

_GROUPS: tuple[tuple[str, list[ParamSpec]], ...] = (
    ('The run and its reference profile', _RUN),
    ('The start pose', _START),
    ('The tracking law and its gains', _LAW),
    ('The envelope of the reference, for the bounds', _ENVELOPE),
    ('How the nodes run', _NODES),
    ("The controller: bound monitor, limits, alpha', slip, resets", _CONTROLLER),
    ('Trajectories received at run time', _TRAJECTORIES),
    ('The end of the trajectory', _END),
    ('The recorder', _RECORDER),
    ('diff_drive_base, the realistic base (realtime only)', _BASE),
)

PARAMETERS: dict[str, ParamSpec] = {spec.name: spec for _, specs in _GROUPS for spec in specs}
# Each group's title and parameter names, in schema order.
GROUPS: dict[str, tuple[str, ...]] = {
    title: tuple(spec.name for spec in specs) for title, specs in _GROUPS}
# What the generator and the controller share (the reference and its timing), the gains of
# every law (in the registry's order) and the envelope: the parameter sets of core.params.config
# node_parameters that no node configuration holds.
PROFILE_PARAMETERS: tuple[str, ...] = tuple(spec.name for spec in _RUN)
GAIN_PARAMETERS: tuple[str, ...] = tuple(
    f'gains.{gain}' for spec in LAWS.values() for gain in spec.gain_names)
ENVELOPE_PARAMETERS: tuple[str, ...] = tuple(spec.name for spec in _ENVELOPE)


# ---------------------------------------------------------------------------------------
# Type checking of single values, shared by files and ROS parameters.

def _because(spec: ParamSpec, value: float) -> str:
    """Return ': reason' when value is past a plausibility limit (the high one, or -high)."""
    past = value > spec.high or (value < spec.low and spec.low == -spec.high)
    return f': {spec.reason}' if spec.reason and past else ''


def check_value(spec: ParamSpec, value: Any, where: str) -> Any:
    """Return value if it has the spec's type and range, else raise ScenarioError."""
    def fail(problem: str) -> ScenarioError:
        return ScenarioError(f'{where}: {spec.name}: {problem}')

    if spec.type == 'double':
        if isinstance(value, bool) or not isinstance(value, float):
            hint = f' (write {value}.0: ROS 2 parameters are typed)' \
                if isinstance(value, int) and not isinstance(value, bool) else ''
            raise fail(f'expected a float, got {type(value).__name__} {value!r}{hint}')
        if math.isnan(value):
            raise fail('must be finite, got nan')
        if math.isinf(value) and not spec.unlimited:
            raise fail(f'must be finite, got {value!r} (inf, for "none", is only for limits)')
        if not spec.low <= value <= spec.high:
            raise fail(f'{value!r} is outside [{spec.low:g}, {spec.high:g}]'
                       + _because(spec, value))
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
        problem = plain_name_problem(value) if spec.file_name else None
        if problem is not None:
            raise fail(f'{problem}; it names output files, so it must be a plain file name')
    elif spec.type == 'double_array':
        if not isinstance(value, (list, tuple)) or not value:
            raise fail(f'expected a non-empty list of floats, got {value!r}')
        for item in value:
            if isinstance(item, bool) or not isinstance(item, float) or not math.isfinite(item):
                raise fail(f'every item must be a finite float (write 1.0, not 1), got {item!r}')
            if not spec.low <= item <= spec.high:
                raise fail(f'{item!r} is outside [{spec.low:g}, {spec.high:g}]'
                           + _because(spec, item))
        value = list(value)
    elif spec.type == 'string_array':
        if not isinstance(value, (list, tuple)) or not all(isinstance(i, str) for i in value):
            raise fail(f'expected a list of strings, got {value!r}')
        value = list(value)
    else:  # pragma: no cover - a bad schema entry is a programming error
        raise AssertionError(spec.type)
    return value
