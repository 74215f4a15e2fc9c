"""Scenarios: the parameter schema, and loading ROS 2 parameter files into validated objects.

A scenario file is a ROS 2 parameter file (`node: {ros__parameters: {...}}`, with `/**`
for every node), so the same file is handed to each node with `--params-file`. Nested keys
flatten to dotted parameter names (`profile: {type: terms}` is `profile.type`). Every key is
declared once, in PARAMETERS, with its type, default, range and description: the nodes build
their ROS parameter descriptors from this table, and the loader validates files against it.
The loader types values as ROS's parameter parser does (core.paramfile: `1e9` is a double,
`1` an integer), so a file means the same to `simulate` as to the nodes; a key given twice
is an error.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import partial
import math
import os
from pathlib import Path
import sys
from typing import Any, Callable, Mapping

from .bounds import DEFAULT_Q1_FACTOR, BoundReport, compute_bounds
from .diffdrive import DiffDriveConfig, OdomSchedule
from .errors import ConfigError, CoreError, ScenarioError
from .filenames import plain_name_problem
from .law import Gains
from .laws import LAW_NAMES, LAWS, LawGains, make_gains, matched_gains
from .naming import ROOT, check_namespace, qualified_name
from .paramfile import Located, parse_parameter_yaml
from .reference.constant import ConstantTwist
from .reference.envelope import Envelope
from .reference.figure_eight import FigureEight
from .reference.profile import Profile
from .reference.spline import TrajectoryFile
from .reference.terms import Rational, Sinusoid, TermsProfile, TimeSeries
from .sampling import loop_periods, sampled_stability
from .simulator import StartPose
from .textfiles import SCENARIO_FILE_LIMIT, read_bounded

__all__ = [
    'NODE_NAMES',
    'PARAMETERS',
    'ParamSpec',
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

NODE_NAMES = (
    'reference_generator', 'kinematic_plant', 'tracking_controller', 'recorder',
    'diff_drive_base')
SHIPPED_SCENARIOS = ('curvilinear', 'straight_test1', 'straight_test2', 'spiral_comparative',
                     'real_base', 'skid_steer', 'skid_steer_calibrated')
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


_SPECS = [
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
    ParamSpec('start.x', 'double', 0.0, 'robot x at t = 0 (m), odom frame',
              -DISTANCE_MAX, DISTANCE_MAX, read_only=True, reason=DISTANCE_REASON),
    ParamSpec('start.y', 'double', 0.0, 'robot y at t = 0 (m), odom frame',
              -DISTANCE_MAX, DISTANCE_MAX, read_only=True, reason=DISTANCE_REASON),
    ParamSpec('start.theta', 'double', 0.0, 'robot heading at t = 0 (rad); wrapped to (-pi, pi]',
              read_only=True),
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
    ParamSpec('envelope.from_profile', 'bool', True,
              'take (v_r_min, v_r_max, omega_r_max) from the profile over the duration'),
    ParamSpec('envelope.v_r_min', 'double', 1.0, 'envelope override: v_r_min (m/s)', 0.0,
              SPEED_MAX, reason=SPEED_REASON),
    ParamSpec('envelope.v_r_max', 'double', 1.0, 'envelope override: v_r_max (m/s)', 0.0,
              SPEED_MAX, reason=SPEED_REASON),
    ParamSpec('envelope.omega_r_max', 'double', 0.0, 'envelope override: max |omega_r| (rad/s)',
              0.0, TURN_RATE_MAX, reason=TURN_RATE_REASON),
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
              'odometry and steer for the lateral slip it causes (core/slip.py, skid steer; '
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
              'the slowest reference speed (m/s; v_r > 0): an untimed nav_msgs/Path starts and '
              'ends at it, and the slower stretches of a received trajectory (a start or an '
              'end at rest) are played at it (core/retime.py)', 1e-4, 1e3, read_only=True),
    ParamSpec('trajectory.blend_time', 'double', 1.0,
              'a trajectory that replaces the playing one is blended onto from the current '
              'reference over this long (s; 0: it jumps; core/splice.py)', 0.0, 60.0,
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
    ParamSpec('end_yaw_tolerance', 'double', 0.01,
              'end_behavior stop: at the end of a trajectory a robot off its final heading by '
              'more than this (rad) first turns in place towards it (at most end_hold_time); '
              '0: never', 0.0, math.pi, read_only=True),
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
        to the cascade's k_e (laws.matched_gains, BASELINES.md "Comparing fairly").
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
    from .config import node_parameters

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
    folders = [Path(__file__).resolve().parents[2] / 'config']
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

    Through core.config.BaseConfig (the schema's defaults for what is not given); raises
    ScenarioError naming where and the parameter.
    """
    from .config import BaseConfig  # core.config builds on this module's schema

    config = BaseConfig.from_params(params, where=where)
    try:
        return config.model(), config.schedule()
    except ConfigError as exc:
        raise ScenarioError(f'{where}: base.{exc}') from None
