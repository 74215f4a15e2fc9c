"""The controller options on the emulated skid-steer bases and the ideal plant.

    python bench/skid_steer.py            # core lockstep + node stack in lockstep and real time
    python bench/skid_steer.py --quick    # the core lockstep table only (seconds)
    python bench/skid_steer.py --repeat 3 --json bench/skid_steer.json
    python bench/skid_steer.py --repeat 3 --plants calibrated --controllers simple,icr

Run in the environment `make` gives (the venv, install/setup.sh, the executables on PATH).
Scenario: the slowed Sec. 4.1 of config/skid_steer.yaml (v_r = 0.8 - 0.05 sin t,
omega_r = 0.25 sin(0.25 t), e0 = (0.4, 0.4, 0.2), k_e = 0.5, k_mu = 3.3, 25 s). The figure
is ||(e_x, e_y)|| of the ground truth against the reference, max and mean over t >= 15 s;
"omega roughness" is the RMS of successive omega commands' differences over the same window
(how much odometry noise the alpha' option passes on to the motors).

Controllers:
- analytic: the paper's law (alpha_dot: analytic), the default;
- measured: alpha_dot: measured (the filtered derivative over the odometry stamps);
- simple: issue 11's "simple implementation", the law with alpha' = (alpha_k - alpha_k-1) /
  (t_k - t_k-1) of the measured alpha. In the core table it is written here from
  cascade_law (no code shared with `measured`; alpha' = 0 at the first sample); in the
  node runs it is the controller node with alpha_dot: measured, alpha_dot_time_constant: 0
  and alpha_dot_max_gap: 10 (a plain difference that never restarts; the first sample
  takes the analytic alpha' instead of a spike);
- "+ scale": the same with omega_scale: 1.5 (the base's effective / geometric track);
- icr: slip_compensation: icr (core/law/slip.py: the base's centre of rotation, estimated from
  the odometry, and the heading that allows for the slide), with the analytic alpha' or,
  "icr + measured", alpha_dot: measured; "icr + scale" adds omega_scale: 1.5.

Plants:
- ideal: the unicycle (core: DiffDriveModel without lag, quantisation or limits, 50 Hz;
  nodes: kinematic_plant, lockstep at dt = 0.02 s, or real time at plant_rate 50 Hz, whose
  odometry is the ground truth); "noisy odometry": the same, with the controller fed poses
  with white noise of 1 mm and 1 mrad (std), as from a localiser;
- skid: config/skid_steer.yaml's diff_drive_base (core: core.sim.on_base with the same
  DiffDriveConfig and odometry clock; nodes: `unicycle-tracking run FILE --plant none
  --odom-topic /diff_drive_controller/odom --cmd-vel-topic /diff_drive_controller/cmd_vel`
  with a `diff_drive_base` process beside it, the README's real-base command);
- calibrated: config/skid_steer_calibrated.yaml's, the same base behind a driver that
  converts with the effective track (yaw efficiency 1; slip, lag and limits kept), run the
  same way with that file; "calibrated, noisy odometry" feeds its controller 1 mm / 1 mrad.

Core lockstep means core.sim.on_base: the controller core at each odometry stamp with the
exact reference, the command held until the next stamp (no latency). The node runs take
the kinematic plant's `odom` (its ground truth), the commands and the reference from the
run's bag, and the skid base's `base/ground_truth` (not recorded by `run`) in this
process; each run has a ROS domain of its own in 101-149.
"""

from __future__ import annotations

import argparse
import contextlib
import fcntl
import json
import math
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import tempfile
import time
from typing import Any, Callable, Iterator

import yaml

from unicycle_tracking.core.controller.tracking import TrackingCore
from unicycle_tracking.core.kinematics import wrap_angle
from unicycle_tracking.core.law.alpha_dot import AlphaDotConfig
from unicycle_tracking.core.law.cascade import Gains, cascade_law, tracking_error
from unicycle_tracking.core.law.slip import SlipConfig
from unicycle_tracking.core.params.scenario import (
    Scenario, base_from_params, load_parameter_file, load_scenario, merge_sections,
    resolve_scenario_path)
from unicycle_tracking.core.reference.profile import ReferenceSample
from unicycle_tracking.core.sim.diffdrive import DiffDriveConfig, OdomSchedule
from unicycle_tracking.core.sim.on_base import Controller, core_controller, simulate_on_base

ROOT = Path(__file__).resolve().parents[1]
SCENARIO_FILE = resolve_scenario_path('skid_steer')
# The scenario file of each plant's node runs (the ideal plant: skid_steer's scenario).
PLANT_FILES = {'ideal': SCENARIO_FILE, 'skid': SCENARIO_FILE,
               'calibrated': resolve_scenario_path('skid_steer_calibrated')}
WINDOW = 15.0
ODOM = '/diff_drive_controller/odom'
CMD = '/diff_drive_controller/cmd_vel'
IDEAL = DiffDriveConfig(motor_time_constant=0.0, ticks_per_rev=0, wheel_speed_max=math.inf)

# name -> controller parameters (tracking_controller section of the scenario file).
CONTROLLERS: dict[str, dict[str, Any]] = {
    'analytic': {'alpha_dot': 'analytic', 'omega_scale': 1.0},
    'measured': {'alpha_dot': 'measured', 'omega_scale': 1.0},
    'simple': {'alpha_dot': 'measured', 'alpha_dot_time_constant': 0.0,
               'alpha_dot_max_gap': 10.0, 'omega_scale': 1.0},
    'analytic + scale': {'alpha_dot': 'analytic', 'omega_scale': 1.5},
    'measured + scale': {'alpha_dot': 'measured', 'omega_scale': 1.5},
    'simple + scale': {'alpha_dot': 'measured', 'alpha_dot_time_constant': 0.0,
                       'alpha_dot_max_gap': 10.0, 'omega_scale': 1.5},
    'icr': {'alpha_dot': 'analytic', 'omega_scale': 1.0, 'slip_compensation': 'icr'},
    'icr + measured': {'alpha_dot': 'measured', 'omega_scale': 1.0,
                       'slip_compensation': 'icr'},
    'icr + scale': {'alpha_dot': 'analytic', 'omega_scale': 1.5, 'slip_compensation': 'icr'},
    'icr + measured + scale': {'alpha_dot': 'measured', 'omega_scale': 1.5,
                               'slip_compensation': 'icr'},
}
CONTROLLER_KEYS = ('alpha_dot', 'alpha_dot_time_constant', 'alpha_dot_max_gap', 'omega_scale',
                   'slip_compensation', 'slip_window', 'slip_icr_max')


def simple_controller(gains: Gains, omega_scale: float) -> Controller:
    """Return issue 11's simple implementation: alpha' a plain difference of measured alpha."""
    last: list[tuple[int, float]] = []

    def control(stamp_ns: int, pose: tuple[float, float, float], ref: ReferenceSample
                ) -> tuple[float, float]:
        e = tracking_error(*pose, ref.x, ref.y, ref.theta)
        out = cascade_law(*e, ref.v, ref.omega, ref.dv, ref.domega, gains.k_e, gains.k_mu)
        alpha_dot = 0.0
        if last:
            alpha_dot = wrap_angle(out.alpha - last[0][1]) / ((stamp_ns - last[0][0]) * 1e-9)
        last[:] = [(stamp_ns, out.alpha)]
        return out.v, (ref.omega + alpha_dot - 2.0 * gains.k_mu * out.mu) * omega_scale

    return control


def skid_base(path: Path = SCENARIO_FILE) -> tuple[DiffDriveConfig, OdomSchedule]:
    """Return the emulated base of a scenario file (config/skid_steer.yaml by default)."""
    params = merge_sections(load_parameter_file(path), str(path))
    return base_from_params(params, where=str(path))


def roughness(omega: Any) -> float:
    """Return the RMS of successive omega command differences (rad/s): command noise."""
    steps = [b - a for a, b in zip(omega, omega[1:])]
    return math.sqrt(sum(d * d for d in steps) / len(steps)) if steps else math.nan


def noisy(controller: Controller, position: float, heading: float, seed: int = 0
          ) -> Controller:
    """Return the controller fed a pose with white Gaussian noise (std in m and rad)."""
    rng = random.Random(seed)

    def control(stamp_ns: int, pose: tuple[float, float, float], ref: ReferenceSample
                ) -> tuple[float, float]:
        x, y, theta = pose
        return controller(stamp_ns, (x + rng.gauss(0.0, position), y + rng.gauss(0.0, position),
                                     theta + rng.gauss(0.0, heading)), ref)

    return control


def core_table(scenario: Scenario, names: list[str]) -> list[dict[str, Any]]:
    """Run the named controllers on each plant through core.sim.on_base."""
    rows = []
    skid, schedule = skid_base()
    calibrated, calibrated_schedule = skid_base(PLANT_FILES['calibrated'])
    steady = OdomSchedule(1.0 / scenario.dt)
    plants = {'ideal': (IDEAL, steady, 0.0), 'ideal, noisy odometry': (IDEAL, steady, 1e-3),
              'skid': (skid, schedule, 0.0),
              'calibrated': (calibrated, calibrated_schedule, 0.0),
              'calibrated, noisy odometry': (calibrated, calibrated_schedule, 1e-3)}
    for plant, (config, clock, noise) in plants.items():
        for name in names:
            params = CONTROLLERS[name]
            scale = float(params['omega_scale'])
            if name.startswith('simple'):
                controller = simple_controller(scenario.gains, scale)
            else:
                controller = core_controller(TrackingCore(
                    scenario.gains, scenario.envelope, exact_alignment=True, omega_scale=scale,
                    alpha_dot=AlphaDotConfig(str(params['alpha_dot'])),
                    slip=SlipConfig(str(params.get('slip_compensation', 'none')))))
            if noise:
                controller = noisy(controller, noise, noise)
            run = simulate_on_base(scenario.profile, scenario.gains, scenario.start,
                                   duration=scenario.duration, config=config,
                                   schedule=clock, controller=controller)
            e_max, e_mean = run.after(WINDOW)
            rows.append({'plant': plant, 'controller': name, 'how': 'core lockstep',
                         'max': e_max, 'mean': e_mean,
                         'roughness': roughness(run.command[run.t >= WINDOW, 1])})
    return rows


# -- node runs --------------------------------------------------------------------------------

@contextlib.contextmanager
def domain() -> Iterator[int]:
    """Hold a ROS domain in 101-149 that no other run of this script holds."""
    folder = Path(tempfile.gettempdir()) / 'unicycle_tracking-skid-domains'
    folder.mkdir(parents=True, exist_ok=True)
    candidates = list(range(101, 150))
    random.SystemRandom().shuffle(candidates)
    for candidate in candidates:
        with (folder / f'{candidate}.lock').open('w') as handle:
            try:
                fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                continue
            yield candidate
            return
    raise RuntimeError('no free ROS domain in 101-149')


def scenario_file(folder: Path, controller: dict[str, Any], source: Path = SCENARIO_FILE
                  ) -> Path:
    """Write the scenario file with these controller settings (and a 50 Hz plant)."""
    tree = yaml.safe_load(source.read_text(encoding='utf-8'))
    params = tree['tracking_controller']['ros__parameters']
    for key in CONTROLLER_KEYS:
        params.pop(key, None)
    params.update(controller)
    tree['kinematic_plant'] = {'ros__parameters': {'plant_rate': 50.0}}
    path = folder / 'skid_steer.yaml'
    path.write_text(yaml.safe_dump(tree), encoding='utf-8')
    return path


def cli() -> list[str]:
    """Return the command that starts unicycle-tracking."""
    return ['unicycle-tracking'] if any(
        (Path(p) / 'unicycle-tracking').exists() for p in os.environ['PATH'].split(os.pathsep)
    ) else [sys.executable, '-m', 'unicycle_tracking.cli']


def node_run(scenario: Scenario, plant: str, realtime: bool, controller: dict[str, Any],
             folder: Path) -> dict[str, float]:
    """Run the node stack once; return max/mean ||e|| after WINDOW on the ground truth."""
    import rclpy
    from rclpy.context import Context
    from rclpy.experimental import EventsExecutor
    from nav_msgs.msg import Odometry

    path = scenario_file(folder, controller, PLANT_FILES[plant])
    with domain() as domain_id:
        env = {**os.environ, 'ROS_DOMAIN_ID': str(domain_id),
               'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST'}
        ctx = Context()
        rclpy.init(context=ctx, domain_id=domain_id)
        node = rclpy.create_node('skid_steer_bench', context=ctx)
        truth: list[Odometry] = []
        truth_topic = '/base/ground_truth'  # the kinematic plant's odom is in the bag
        node.create_subscription(Odometry, truth_topic, truth.append, 5000)
        executor = EventsExecutor(context=ctx)
        executor.add_node(node)
        base = None
        bags = Path(tempfile.mkdtemp(prefix='bags-', dir=folder))
        command = [*cli(), 'run', str(path), '--bag-dir', str(bags)]
        if plant != 'ideal':
            command += ['--plant', 'none', '--odom-topic', ODOM, '--cmd-vel-topic', CMD]
            base = subprocess.Popen(
                ['diff_drive_base', '--ros-args', '--params-file', str(path),
                 '-r', f'odom:={ODOM}', '-r', f'cmd_vel:={CMD}'],
                env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT,
                start_new_session=True)
        elif realtime:
            command.append('--realtime')
        try:
            deadline = time.monotonic() + 20.0
            while time.monotonic() < deadline and node.count_publishers(truth_topic) == 0 \
                    and base is not None:
                executor.spin_once(timeout_sec=0.1)
            for _ in range(10):
                executor.spin_once(timeout_sec=0.1)  # let discovery settle before the run
            truth.clear()
            run = subprocess.Popen(command, env=env, stdout=subprocess.PIPE,
                                   stderr=subprocess.STDOUT, text=True)
            deadline = time.monotonic() + scenario.duration * (1.0 if realtime else 0.2) + 120
            while run.poll() is None and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.1)
            if run.poll() is None:
                run.send_signal(signal.SIGINT)
            output = run.communicate(timeout=30)[0]
            for _ in range(5):
                executor.spin_once(timeout_sec=0.05)
            if run.returncode != 0:
                raise RuntimeError(f'run exited {run.returncode}:\n{output}')
        finally:
            if base is not None:
                base.send_signal(signal.SIGINT)
                base.wait(timeout=15)
            executor.shutdown()
            node.destroy_node()
            rclpy.try_shutdown(context=ctx)
    bag = next(p for p in bags.iterdir() if p.is_dir() and not p.name.endswith('.logs'))
    based = plant != 'ideal'
    start_ns, omega, recorded = read_bag(bag, scenario, CMD if based else '/cmd_vel',
                                         None if based else '/odom')
    result = errors_after(scenario, [_pose(m) for m in truth] if based else recorded,
                          start_ns)
    result['roughness'] = roughness([w for stamp, w in sorted(omega)
                                     if stamp >= start_ns + WINDOW * 1e9])
    return result


def _ns(msg: Any) -> int:
    return int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)


def read_bag(bag: Path, scenario: Scenario, cmd_topic: str, truth_topic: str | None
             ) -> tuple[int, list[tuple[int, float]], list[tuple[int, float, float, float]]]:
    """Return the reference's t = 0 stamp, the (stamp, omega) sent and the truth poses.

    t = 0 is found from the first recorded reference sample, whose profile time is solved
    from its position (that sample may be later than t = 0: the recorder can match the
    generator a moment after it started).
    """
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    first: tuple[int, float, float] | None = None
    omega: list[tuple[int, float]] = []
    truth: list[tuple[int, float, float, float]] = []
    topics = ('/reference', cmd_topic, truth_topic)
    with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if c.topic in topics]
        for conn, _, raw in reader.messages(connections=conns):
            msg = reader.deserialize(raw, conn.msgtype)
            if conn.topic == cmd_topic:
                omega.append((_ns(msg), msg.twist.angular.z))
            elif conn.topic == truth_topic:
                truth.append(_pose(msg))
            elif first is None or _ns(msg) < first[0]:
                first = (_ns(msg), msg.pose.pose.position.x, msg.pose.pose.position.y)
    if first is None:
        raise RuntimeError(f'{bag}: no reference')
    return first[0] - round(profile_time(scenario, first[1], first[2]) * 1e9), omega, truth


def profile_time(scenario: Scenario, x: float, y: float, horizon: float = 2.0) -> float:
    """Return the profile time in [0, horizon] whose reference position is (x, y)."""
    def miss(t: float) -> float:
        r = scenario.profile.sample(t)
        return math.hypot(r.x - x, r.y - y)

    grid = [k * 1e-3 for k in range(round(horizon / 1e-3) + 1)]
    best = min(grid, key=miss)
    low, high = max(0.0, best - 1e-3), min(horizon, best + 1e-3)
    for _ in range(60):  # golden section on the bracket around the grid's best
        a, b = high - 0.618 * (high - low), low + 0.618 * (high - low)
        if miss(a) < miss(b):
            high = b
        else:
            low = a
    t = 0.5 * (low + high)
    if miss(t) > 1e-6:
        raise RuntimeError(f'no profile time within {horizon:g} s is at ({x:g}, {y:g})')
    return t


def _pose(msg: Any) -> tuple[int, float, float, float]:
    q = msg.pose.pose.orientation
    return (_ns(msg), msg.pose.pose.position.x, msg.pose.pose.position.y,
            2.0 * math.atan2(q.z, q.w))


def errors_after(scenario: Scenario, truth: list[tuple[int, float, float, float]],
                 start_ns: int) -> dict[str, float]:
    """Return max/mean ||e|| of the truth against the profile, t from the reference start."""
    values = []
    for stamp, x, y, theta in truth:
        t = (stamp - start_ns) * 1e-9
        if WINDOW <= t <= scenario.duration:
            r = scenario.profile.sample(t)
            e_x, e_y, _ = tracking_error(x, y, theta, r.x, r.y, r.theta)
            values.append(math.hypot(e_x, e_y))
    if len(values) < 100:
        raise RuntimeError(f'only {len(values)} ground-truth samples after {WINDOW:g} s')
    stamps = sorted(stamp for stamp, *_ in truth if stamp >= start_ns)
    gap = max((b - a) * 1e-9 for a, b in zip(stamps, stamps[1:]))
    return {'max': max(values), 'mean': sum(values) / len(values), 'samples': len(values),
            'max_odom_gap': gap}


def node_table(scenario: Scenario, repeat: int, log: Callable[[str], None],
               plants: list[str], names: list[str]) -> list[dict[str, Any]]:
    """Run the node stack for each plant, time mode and controller."""
    ideal = [name for name in names if 'scale' not in name]
    cases = []
    if 'ideal' in plants:
        cases += [('ideal', False, name) for name in ideal]
        cases += [('ideal', True, name) for name in ideal]
    cases += [('skid', True, name) for name in names if 'skid' in plants]
    cases += [('calibrated', True, name) for name in names if 'calibrated' in plants]
    rows = []
    with tempfile.TemporaryDirectory(prefix='skid-bench-') as tmp:
        for plant, realtime, name in cases:
            how = 'nodes real time' if realtime else 'nodes lockstep'
            runs = [node_run(scenario, plant, realtime, CONTROLLERS[name], Path(tmp))
                    for _ in range(repeat if realtime else 1)]
            row = {'plant': plant, 'controller': name, 'how': how, 'runs': runs,
                   **{key: statistics_median([r[key] for r in runs])
                      for key in ('max', 'mean', 'roughness')},
                   'max_odom_gap': max(r['max_odom_gap'] for r in runs)}
            log(f'{plant:5s} {how:15s} {name:17s} max {row["max"] * 1e3:7.2f} mm, '
                f'mean {row["mean"] * 1e3:7.2f} mm, longest odometry gap '
                f'{row["max_odom_gap"] * 1e3:.0f} ms, load {os.getloadavg()[0]:.1f}')
            rows.append(row)
    return rows


def statistics_median(values: list[float]) -> float:
    """Return the median."""
    data = sorted(values)
    mid = len(data) // 2
    return data[mid] if len(data) % 2 else 0.5 * (data[mid - 1] + data[mid])


def markdown(rows: list[dict[str, Any]]) -> str:
    """Return the results as a markdown table (mm)."""
    lines = ['| plant | how | controller | max ‖e‖ after 15 s | mean ‖e‖ after 15 s | '
             'ω roughness |', '|---|---|---|---|---|---|']
    for row in rows:
        spread = ''
        if len(row.get('runs', [])) > 1:
            spread = ' ({:.1f}–{:.1f})'.format(*(1e3 * f(r['max'] for r in row['runs'])
                                                 for f in (min, max)))
        lines.append(f'| {row["plant"]} | {row["how"]} | {row["controller"]} | '
                     f'{row["max"] * 1e3:.1f} mm{spread} | {row["mean"] * 1e3:.1f} mm | '
                     f'{row["roughness"]:.4f} rad/s |')
    return '\n'.join(lines)


def main(argv: list[str] | None = None) -> int:
    """Measure; print the table; optionally write JSON."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--quick', action='store_true', help='the core lockstep table only')
    parser.add_argument('--repeat', type=int, default=1, help='real-time runs per case')
    parser.add_argument('--json', type=Path, help='write the results here')
    parser.add_argument('--plants', default=','.join(PLANT_FILES),
                        help='node runs on these plants (comma-separated; default: all)')
    parser.add_argument('--controllers', default=','.join(CONTROLLERS),
                        help='these controllers only (comma-separated; default: all)')
    options = parser.parse_args(argv)
    if options.repeat < 1:
        parser.error('--repeat must be >= 1')
    plants = [p for p in options.plants.split(',') if p]
    names = [n.strip() for n in options.controllers.split(',') if n.strip()]
    for plant in plants:
        if plant not in PLANT_FILES:
            parser.error(f'--plants: unknown plant {plant!r} (one of {", ".join(PLANT_FILES)})')
    for name in names:
        if name not in CONTROLLERS:
            parser.error(f'--controllers: unknown controller {name!r} '
                         f'(one of {", ".join(CONTROLLERS)})')
    scenario = load_scenario(SCENARIO_FILE)
    started = time.monotonic()
    load_before = os.getloadavg()[0]
    rows = core_table(scenario, names)
    if not options.quick:
        rows += node_table(scenario, options.repeat,
                           lambda text: print(text, file=sys.stderr, flush=True), plants, names)
    print(markdown(rows))
    load = (load_before, os.getloadavg()[0])
    print(f'\n({time.monotonic() - started:.0f} s; scenario {SCENARIO_FILE.name}, '
          f'window t >= {WINDOW:g} s, ground truth; load average {load[0]:.1f} before, '
          f'{load[1]:.1f} after, {os.cpu_count()} cores)')
    if options.json:
        options.json.write_text(json.dumps(
            {'scenario': str(SCENARIO_FILE.relative_to(ROOT)), 'window_s': WINDOW,
             'load_average': load, 'rows': rows}, indent=1), encoding='utf-8')
    return 0


if __name__ == '__main__':
    sys.exit(main())
