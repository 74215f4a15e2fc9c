"""The ROS-free core: kinematics, the error transform, the laws, bounds, profiles, sims.

Nothing here imports rclpy or ROS messages; the nodes are thin wrappers over these functions.
"""

from __future__ import annotations

from .errors import ConfigError, CoreError, ProfileError, ScenarioError
from .kinematics import integrate_arc, wrap_angle
from .law.baselines import KanayamaGains, LinearCascadeGains, kanayama_law, linear_cascade_law
from .law.bounds import BoundReport, StartCheck, check_start, compute_bounds, d_positive, within_s
from .law.cascade import Gains, LawOutput, cascade_law, error_norm, pose_from_error, tracking_error
from .law.registry import LAW_NAMES, LAWS, LawGains, evaluate_law, make_gains, matched_gains
from .params.scenario import Scenario, load_scenario, scenario_from_params
from .reference.constant import ConstantTwist
from .reference.envelope import Envelope
from .reference.figure_eight import FigureEight
from .reference.profile import Profile, ReferenceSample
from .reference.spline import TrajectoryFile
from .reference.terms import TermsProfile, TimeSeries
from .sim.pure import CSV_COLUMNS, SimResult, StartPose, simulate_continuous, simulate_sampled
from .study.metrics import TrackingMetrics, decay_rate, settling_time, tracking_metrics

__all__ = [
    'BoundReport', 'CSV_COLUMNS', 'ConfigError', 'ConstantTwist', 'CoreError', 'Envelope',
    'FigureEight', 'Gains', 'KanayamaGains', 'LAWS', 'LAW_NAMES', 'LawGains', 'LawOutput',
    'LinearCascadeGains', 'Profile', 'ProfileError', 'ReferenceSample',
    'Scenario', 'ScenarioError', 'SimResult', 'StartCheck', 'StartPose', 'TermsProfile',
    'TimeSeries', 'TrackingMetrics', 'TrajectoryFile', 'cascade_law', 'check_start',
    'compute_bounds', 'd_positive', 'decay_rate', 'error_norm', 'evaluate_law', 'integrate_arc',
    'kanayama_law', 'linear_cascade_law', 'make_gains', 'matched_gains',
    'load_scenario', 'pose_from_error', 'scenario_from_params', 'settling_time',
    'simulate_continuous', 'simulate_sampled', 'tracking_error', 'tracking_metrics',
    'within_s', 'wrap_angle',
]
