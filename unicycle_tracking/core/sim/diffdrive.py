"""A realistic differential-drive base: wheel limits, motor lag, encoders and odometry.

This is the ROS-free model behind the `diff_drive_base` node, the realistic sibling of the
ideal unicycle (15) of `kinematic_plant`. It behaves like a small robot driven through
ros2_control's diff_drive_controller:

1. Command -> wheel targets. (v, omega) becomes the wheel speeds
   w_R = (v + omega b/2) / r, w_L = (v - omega b/2) / r (rad/s). When one exceeds
   `wheel_speed_max`, both are scaled by the same factor, which keeps the curvature
   omega / v (the turning radius) and lowers the speed, as a curvature-preserving motor
   driver does.
2. Motor lag. Each wheel speed follows its target through a first-order lag,
   tau w' = w_target - w, solved exactly over a sub-step with the target held:
   w(t + h) = w_t + (w - w_t) e^(-h/tau), and the wheel angle advances by the exact integral
   w_t h + (w - w_t) tau (1 - e^(-h/tau)). tau = 0 is an ideal motor (w = w_target).
3. True pose. From the wheel-angle increments of the sub-step the body moves
   ds = r (dphi_R + dphi_L) / 2 and turns dtheta = r (dphi_R - dphi_L) / b; the pose follows
   the exact arc of integrate_arc with (ds/h, dtheta/h) over h.
4. Encoders. Each wheel's measured angle is its true angle plus, optionally, a random walk
   of white Gaussian increments (std `encoder_noise` rad per sub-step: encoder jitter and
   wheel slip; seeded, so runs are reproducible). The reading is quantised to whole ticks,
   floor(angle / tick) * tick, tick = 2 pi / ticks_per_rev (0 ticks: no quantisation).
5. Odometry. Dead-reckoned from the reading increments, as diff_drive_controller does with
   position feedback: the same arc formula as step 3, with the encoder increments instead
   of the true ones. The velocity estimate is the rolling mean of the last
   `velocity_window` increments (sum of increments over sum of sub-step lengths, so that
   uneven sub-steps weigh correctly; diff_drive_controller's velocity_rolling_window_size).

So odometry drifts from the true pose. With floor quantisation each cumulative wheel
distance is off by at most one tick length delta = r * 2 pi / ticks, which gives
(see `quantisation_bound`): |theta_odom - theta| < delta / b at every instant (it does not
accumulate: the heading telescopes) and
||p_odom - p|| <= delta (1 + Theta) + (delta / b) L, with L the path length and Theta the
total absolute turning so far (summation by parts of the per-step increment errors).
(The bound is for the ideal base: skid adds errors that encoders cannot see.)

Skid steering (off by default: the ideal differential drive above). A 4-wheel skid-steer
base has two sides of two wheels each; `wheel_targets` then gives the two side speeds, and the
same curvature-preserving saturation scales both sides, as skid-steer motor drivers (mixing
controllers) do. The tyres scrub when it turns, which the model takes as two kinematic
effects on the true motion (step 3):
- `yaw_efficiency` eta in (0, 1]: the body turns at eta r (w_R - w_L) / b, less than the
  wheels ask (an effective track b / eta; eta = 2/3 is the "1.5 x the geometric track" of
  many skid-steer bases);
- `lateral_slip` c (m): base_link slides sideways at v_y = -c omega (body frame, omega the
  true yaw rate), that is out of the turn for c > 0, as a skid-steer base driving forward
  does: its instantaneous centre of rotation lies c ahead of base_link (Mandow et al. 2007,
  "Experimental kinematics for wheeled skid-steer mobile robots"). The point
  P = base_link + c (cos theta, sin theta) then has no lateral velocity: P moves on the
  exact unicycle arc with (ds/h, dtheta/h), and base_link is carried with it, so the
  sub-step is still exact.
Wheel encoders see neither effect; `odom_source: ground_truth` publishes the true pose and
twist instead (an odometry that sees the slip: a simulator's odometry plugin, motion capture
or a fused localisation), `encoders` (the default) dead-reckons as above.

Command path (diff_drive_controller's speed limiter, off by default): before the wheel
targets, the command (v, omega) is limited, in its order, in rate (|dv/dt| <=
`linear_accel_max`, |domega/dt| <= `angular_accel_max`, relative to the last limited command,
per sub-step) and then in size (|v| <= `linear_speed_max`, |omega| <= `angular_speed_max`).
A zero command after the timeout therefore brakes at the acceleration limit.

`OdomSchedule` gives the odometry's publishing instants: intervals of 1 / rate, spread
uniformly by +-`jitter`, and, at `gap_rate` gaps per second on average, an interval drawn
uniformly up to `gap_max` instead (a loop that misses its deadlines now and then).

Covariances (`pose_covariance_diagonal`, `twist_covariance_diagonal`; the order of
nav_msgs/Odometry: x, y, z, roll, pitch, yaw) are constant diagonals, as diff_drive_controller
publishes them. The defaults are those of the ros2_control demos' diffbot
(0.001 m^2 / 0.001 (m/s)^2 for x, y; 0.01 rad^2 / 0.01 (rad/s)^2 for yaw) with 1e6 on the
planar base's unobserved z, roll and pitch (robot_localization's convention for "unknown").
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
import math
import random
from typing import Iterator

from ..errors import ConfigError
from ..kinematics import integrate_arc

__all__ = [
    'DEFAULT_POSE_COVARIANCE',
    'DEFAULT_TWIST_COVARIANCE',
    'DiffDriveConfig',
    'DiffDriveModel',
    'ODOM_SOURCES',
    'OdomSchedule',
    'covariance_matrix',
    'quantisation_bound',
]

ODOM_SOURCES = ('encoders', 'ground_truth')
UNKNOWN = 1e6
DEFAULT_POSE_COVARIANCE = (1e-3, 1e-3, UNKNOWN, UNKNOWN, UNKNOWN, 1e-2)
DEFAULT_TWIST_COVARIANCE = (1e-3, 1e-3, UNKNOWN, UNKNOWN, UNKNOWN, 1e-2)


def _positive(name: str, value: float, *, allow_inf: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{name} must be a number, got {type(value).__name__} {value!r}')
    if math.isnan(value) or value <= 0.0 or (math.isinf(value) and not allow_inf):
        extra = ' (inf for none)' if allow_inf else ''
        raise ConfigError(f'{name} must be finite and > 0{extra}, got {value!r}')


def _non_negative(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{name} must be a number, got {type(value).__name__} {value!r}')
    if not (math.isfinite(value) and value >= 0.0):
        raise ConfigError(f'{name} must be finite and >= 0, got {value!r}')


def _finite(name: str, value: float) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f'{name} must be a number, got {type(value).__name__} {value!r}')
    if not math.isfinite(value):
        raise ConfigError(f'{name} must be finite, got {value!r}')


def _integer(name: str, value: int, low: int) -> None:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f'{name} must be an integer, got {type(value).__name__} {value!r}')
    if value < low:
        raise ConfigError(f'{name} must be >= {low}, got {value}')


def _covariance(name: str, values: tuple[float, ...]) -> None:
    if len(values) != 6:
        raise ConfigError(f'{name} needs 6 values (x, y, z, roll, pitch, yaw), '
                          f'got {len(values)}')
    for value in values:
        _non_negative(f'{name} entry', value)


@dataclass(frozen=True)
class DiffDriveConfig:
    """Geometry, motors, encoders and odometry of a differential-drive base (SI units).

    wheel_radius r (m) and wheel_separation b (m, between the wheel contact points);
    wheel_speed_max: limit on each wheel's |speed| (rad/s; inf for none);
    motor_time_constant tau (s) of each wheel's first-order lag (0: ideal motor);
    ticks_per_rev: encoder resolution (0: no quantisation);
    encoder_noise: std (rad) of each wheel's measurement error increment per sub-step;
    seed of the noise generator; velocity_window: sub-steps in the odometry's rolling mean;
    pose/twist covariance diagonals (x, y, z, roll, pitch, yaw), published as they are.
    Skid steering: yaw_efficiency eta in (0, 1] and lateral_slip c (m; v_y = -c omega);
    odom_source 'encoders' or 'ground_truth'. Command path: linear/angular speed and
    acceleration limits (m/s, rad/s, m/s^2, rad/s^2; inf for none).
    """

    wheel_radius: float = 0.05
    wheel_separation: float = 0.3
    wheel_speed_max: float = 50.0
    motor_time_constant: float = 0.05
    ticks_per_rev: int = 4096
    encoder_noise: float = 0.0
    seed: int = 0
    velocity_window: int = 10
    pose_covariance_diagonal: tuple[float, ...] = DEFAULT_POSE_COVARIANCE
    twist_covariance_diagonal: tuple[float, ...] = DEFAULT_TWIST_COVARIANCE
    yaw_efficiency: float = 1.0
    lateral_slip: float = 0.0
    odom_source: str = 'encoders'
    linear_speed_max: float = math.inf
    angular_speed_max: float = math.inf
    linear_accel_max: float = math.inf
    angular_accel_max: float = math.inf

    def __post_init__(self) -> None:
        _positive('wheel_radius', self.wheel_radius)
        _positive('wheel_separation', self.wheel_separation)
        _positive('wheel_speed_max', self.wheel_speed_max, allow_inf=True)
        _non_negative('motor_time_constant', self.motor_time_constant)
        _integer('ticks_per_rev', self.ticks_per_rev, 0)
        _non_negative('encoder_noise', self.encoder_noise)
        _integer('seed', self.seed, 0)
        _integer('velocity_window', self.velocity_window, 1)
        object.__setattr__(self, 'pose_covariance_diagonal',
                           tuple(self.pose_covariance_diagonal))
        object.__setattr__(self, 'twist_covariance_diagonal',
                           tuple(self.twist_covariance_diagonal))
        _covariance('pose_covariance_diagonal', self.pose_covariance_diagonal)
        _covariance('twist_covariance_diagonal', self.twist_covariance_diagonal)
        _positive('yaw_efficiency', self.yaw_efficiency)
        if self.yaw_efficiency > 1.0:
            raise ConfigError(f'yaw_efficiency must be <= 1 (a base turns at most as its '
                              f'wheels ask), got {self.yaw_efficiency!r}')
        _finite('lateral_slip', self.lateral_slip)
        if self.odom_source not in ODOM_SOURCES:
            raise ConfigError(f'odom_source must be one of {", ".join(ODOM_SOURCES)}, '
                              f'got {self.odom_source!r}')
        for name in ('linear_speed_max', 'angular_speed_max', 'linear_accel_max',
                     'angular_accel_max'):
            _positive(name, getattr(self, name), allow_inf=True)

    @property
    def limits_command(self) -> bool:
        """Whether any limit of the command path is finite."""
        return any(math.isfinite(value) for value in (
            self.linear_speed_max, self.angular_speed_max, self.linear_accel_max,
            self.angular_accel_max))

    def limit_command(self, v: float, omega: float, previous: tuple[float, float], dt: float
                      ) -> tuple[float, float]:
        """Return (v, omega) through the speed limiter, dt (s) after the `previous` output.

        As diff_drive_controller's SpeedLimiter: the rate first (relative to the previous
        limited command), then the size.
        """
        dv, dw = self.linear_accel_max * dt, self.angular_accel_max * dt
        v = min(max(v, previous[0] - dv), previous[0] + dv)
        omega = min(max(omega, previous[1] - dw), previous[1] + dw)
        v = min(max(v, -self.linear_speed_max), self.linear_speed_max)
        omega = min(max(omega, -self.angular_speed_max), self.angular_speed_max)
        return v, omega

    @property
    def tick(self) -> float:
        """One encoder tick (rad); 0 without quantisation."""
        return 2.0 * math.pi / self.ticks_per_rev if self.ticks_per_rev else 0.0

    @property
    def speed_max(self) -> float:
        """The largest body speed |v| when driving straight (m/s)."""
        return self.wheel_speed_max * self.wheel_radius

    def wheel_targets(self, v: float, omega: float) -> tuple[float, float]:
        """Return the limited wheel-speed targets (left, right) in rad/s for (v, omega)."""
        half = omega * self.wheel_separation / 2.0
        left = (v - half) / self.wheel_radius
        right = (v + half) / self.wheel_radius
        peak = max(abs(left), abs(right))
        if peak > self.wheel_speed_max:
            scale = self.wheel_speed_max / peak
            left *= scale
            right *= scale
        return left, right


def covariance_matrix(diagonal: tuple[float, ...]) -> list[float]:
    """Return the row-major 6x6 covariance with the given diagonal (nav_msgs layout)."""
    matrix = [0.0] * 36
    for i, value in enumerate(diagonal):
        matrix[7 * i] = float(value)
    return matrix


@dataclass(frozen=True)
class OdomSchedule:
    """When a base publishes odometry: a nominal rate (Hz), jitter (s) and gaps.

    Each interval is 1 / rate + U(-jitter, +jitter); with probability gap_rate / rate (that
    is, gap_rate gaps per second on average) it is U(1 / rate + jitter, gap_max) instead.
    Seeded, so a run is reproducible. jitter = gap_rate = 0 is a steady clock.
    """

    rate: float = 50.0
    jitter: float = 0.0
    gap_rate: float = 0.0
    gap_max: float = 0.0
    seed: int = 0

    def __post_init__(self) -> None:
        _positive('odom_rate', self.rate)
        _non_negative('odom_jitter', self.jitter)
        _non_negative('odom_gap_rate', self.gap_rate)
        _non_negative('odom_gap_max', self.gap_max)
        _integer('seed', self.seed, 0)
        if not self.jitter < self.period:
            raise ConfigError(f'odom_jitter must be < 1 / odom_rate = {self.period:g} s, '
                              f'got {self.jitter!r}')
        if self.gap_rate > self.rate:
            raise ConfigError(f'odom_gap_rate must be <= odom_rate ({self.rate:g}), '
                              f'got {self.gap_rate!r}')
        if self.gap_rate > 0.0 and not self.gap_max > self.period + self.jitter:
            raise ConfigError(f'odom_gap_max must be > 1 / odom_rate + odom_jitter = '
                              f'{self.period + self.jitter:g} s when odom_gap_rate > 0, '
                              f'got {self.gap_max!r}')

    @property
    def period(self) -> float:
        """The nominal interval 1 / rate (s)."""
        return 1.0 / self.rate

    def intervals(self) -> Iterator[float]:
        """Yield the intervals (s) between successive odometry messages, forever."""
        rng = random.Random(self.seed)
        period, jitter = self.period, self.jitter
        gap_chance = self.gap_rate / self.rate
        while True:
            if gap_chance > 0.0 and rng.random() < gap_chance:
                yield rng.uniform(period + jitter, self.gap_max)
            elif jitter > 0.0:
                yield period + rng.uniform(-jitter, jitter)
            else:
                yield period


def quantisation_bound(config: DiffDriveConfig, path_length: float, turning: float
                       ) -> tuple[float, float]:
    """Return (position bound in m, heading bound in rad) of odometry - truth, no noise.

    The heading bound delta / b holds at every instant (the heading telescopes); the
    position bound delta (1 + turning) + (delta / b) path_length grows with the path length
    and the total absolute turning (rad). delta = r * tick is one tick at the wheel rim.
    The floor readings make each wheel's distance error lie in (-delta, 0], so the left-right
    difference, hence b times the heading error, lies in (-delta, delta).
    """
    delta = config.wheel_radius * config.tick
    return (delta * (1.0 + turning) + delta / config.wheel_separation * path_length,
            delta / config.wheel_separation)


class DiffDriveModel:
    """The state of one base: wheel speeds and angles, encoders, true pose and odometry.

    Angles stay unwrapped (theta and the odometry's heading are continuous).
    """

    def __init__(self, config: DiffDriveConfig | None = None, x: float = 0.0, y: float = 0.0,
                 theta: float = 0.0) -> None:
        for name, value in (('x', x), ('y', y), ('theta', theta)):
            if not math.isfinite(value):
                raise ConfigError(f'start {name} must be finite, got {value!r}')
        self.config = config or DiffDriveConfig()
        self.rng = random.Random(self.config.seed)
        self.time = 0.0
        # Wheels: (left, right) speeds (rad/s), true angles (rad), measured angles (rad).
        self.wheel_speed = [0.0, 0.0]
        self.wheel_angle = [0.0, 0.0]
        self.measured_angle = [0.0, 0.0]
        self.reading = [0.0, 0.0]
        self.target = (0.0, 0.0)
        self.applied = (0.0, 0.0)  # the command after the speed limiter
        # True pose and twist (v forward, v_lateral sideways, both in the body frame),
        # odometry pose and velocity estimate.
        self.x, self.y, self.theta = float(x), float(y), float(theta)
        self.v = 0.0
        self.v_lateral = 0.0
        self.omega = 0.0
        self.odom_x, self.odom_y, self.odom_theta = float(x), float(y), float(theta)
        self._window: deque[tuple[float, float, float]] = deque(
            maxlen=self.config.velocity_window)
        self.path_length = 0.0
        self.turning = 0.0

    # -- reading the state -----------------------------------------------------------------

    @property
    def true_pose(self) -> tuple[float, float, float]:
        """Return the true (x, y, theta)."""
        return self.x, self.y, self.theta

    @property
    def true_twist(self) -> tuple[float, float]:
        """Return the true body twist (v, omega) from the actual wheel speeds.

        With lateral slip the body also moves sideways at v_lateral = c omega.
        """
        return self.v, self.omega

    @property
    def odom_pose(self) -> tuple[float, float, float]:
        """Return the odometry's (x, y, theta): dead-reckoned, or the truth (odom_source)."""
        if self.config.odom_source == 'ground_truth':
            return self.x, self.y, self.theta
        return self.odom_x, self.odom_y, self.odom_theta

    @property
    def odom_twist(self) -> tuple[float, float]:
        """Return the odometry's (v, omega): a rolling mean of the readings, or the truth."""
        if self.config.odom_source == 'ground_truth':
            return self.v, self.omega
        total = sum(h for h, _, _ in self._window)
        if total <= 0.0:
            return 0.0, 0.0
        return (sum(ds for _, ds, _ in self._window) / total,
                sum(dth for _, _, dth in self._window) / total)

    # -- advancing ---------------------------------------------------------------------------

    def _body(self, d_left: float, d_right: float) -> tuple[float, float]:
        """Return (ds, dtheta) of wheel-angle increments (rad)."""
        r, b = self.config.wheel_radius, self.config.wheel_separation
        return r * (d_left + d_right) / 2.0, r * (d_right - d_left) / b

    def step(self, v: float, omega: float, dt: float) -> None:
        """Advance by one sub-step dt (s) with the command (v, omega) held."""
        if not (math.isfinite(v) and math.isfinite(omega)):
            raise ConfigError(f'the command must be finite, got v = {v!r}, omega = {omega!r}')
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigError(f'a step must be finite and > 0, got dt = {dt!r}')
        cfg = self.config
        if cfg.limits_command:
            v, omega = self.applied = cfg.limit_command(v, omega, self.applied, dt)
        self.target = cfg.wheel_targets(v, omega)
        tau = cfg.motor_time_constant
        decay = math.exp(-dt / tau) if tau > 0.0 else 0.0
        increments = [0.0, 0.0]
        for i in (0, 1):
            target, speed = self.target[i], self.wheel_speed[i]
            gap = speed - target
            increments[i] = target * dt + gap * tau * (1.0 - decay)
            self.wheel_speed[i] = target + gap * decay
            self.wheel_angle[i] += increments[i]
        # True motion: the exact arc of the sub-step's mean body twist; with skid, the body
        # turns eta times the wheels' rate and P = base_link - c (cos, sin) moves on the arc.
        ds, dth = self._body(increments[0], increments[1])
        eta, slip = cfg.yaw_efficiency, cfg.lateral_slip
        dth *= eta
        if slip:
            px, py, self.theta = integrate_arc(
                self.x + slip * math.cos(self.theta), self.y + slip * math.sin(self.theta),
                self.theta, ds / dt, dth / dt, dt)
            self.x, self.y = px - slip * math.cos(self.theta), py - slip * math.sin(self.theta)
        else:
            self.x, self.y, self.theta = integrate_arc(self.x, self.y, self.theta, ds / dt,
                                                       dth / dt, dt)
        self.path_length += abs(ds)
        self.turning += abs(dth)
        self.v, self.omega = self._body(self.wheel_speed[0], self.wheel_speed[1])
        self.omega *= eta
        self.v_lateral = -slip * self.omega
        # Encoders: measured angle (with its noise walk), quantised reading.
        tick = cfg.tick
        deltas = [0.0, 0.0]
        for i in (0, 1):
            self.measured_angle[i] += increments[i]
            if cfg.encoder_noise > 0.0:
                self.measured_angle[i] += self.rng.gauss(0.0, cfg.encoder_noise)
            reading = (math.floor(self.measured_angle[i] / tick) * tick if tick
                       else self.measured_angle[i])
            deltas[i] = reading - self.reading[i]
            self.reading[i] = reading
        # Odometry: dead reckoning from the reading increments, exact arc.
        ods, odth = self._body(deltas[0], deltas[1])
        self.odom_x, self.odom_y, self.odom_theta = integrate_arc(
            self.odom_x, self.odom_y, self.odom_theta, ods, odth, 1.0)
        self._window.append((dt, ods, odth))
        self.time += dt

    def advance(self, v: float, omega: float, duration: float, max_step: float) -> int:
        """Advance by duration (s) in equal sub-steps of at most max_step; return their count."""
        if not (math.isfinite(max_step) and max_step > 0.0):
            raise ConfigError(f'max_step must be finite and > 0, got {max_step!r}')
        if not math.isfinite(duration) or duration < 0.0:
            raise ConfigError(f'duration must be finite and >= 0, got {duration!r}')
        if duration == 0.0:
            return 0
        count = max(1, math.ceil(duration / max_step - 1e-9))
        for _ in range(count):
            self.step(v, omega, duration / count)
        return count
