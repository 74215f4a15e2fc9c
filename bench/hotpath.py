"""5b. Where the controller's per-message time goes, in the real lockstep stack (one process).

The real plant, generator and controller on one EventsExecutor (as bench/lockstep.py's
`stack` in one process), three kinds of run, interleaved in rotating order:
- `plain`: nothing added; the executor thread's CPU per step (the reference figure);
- `probes`: timing probes (time.perf_counter_ns) around the controller's own pieces: its
  three callbacks, the decoders, the core's input checks and alignment buffer, compute()
  with the law, the error and the monitor inside it, the encoders, each publish() and the
  status check. Each probe's inclusive time is corrected for the probes' own cost (measured
  on a no-op first: the bracket inside a probe, and what a probe adds to its caller), and
  its self time is its inclusive time less its probed children's. Some 20 probes cost well
  under the profilers' overhead, so these are the absolute figures;
- `cprofile`: cProfile over the stepping (every Python call on that thread, the executor's
  C++ time in its spin_once): the top functions by own time per step, and the controller's
  callbacks' cumulative time under the profiler. cProfile's per-call overhead inflates small
  functions, so its shares, not its microseconds, are the evidence.
The package is not changed: probes wrap class attributes and instance attributes inside this
benchmark's child process only.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
import cProfile
import pstats
from pathlib import Path
import time
from typing import Any

from bench.common import emit, fmt, new_domain, ros_env, run_child, scenario_file, spread

SCENARIO = 'curvilinear'
KINDS = ('plain', 'probes', 'cprofile')

# Class and module probes are installed before the nodes are built (the subscriptions hold
# bound methods) and removed after the run; instance probes go on the built controller.
CALLBACKS = ('odom callback', 'reference callback', 'accel callback')


class Probes:
    """Inclusive and self time per label, corrected for the probes' own cost."""

    def __init__(self) -> None:
        self.incl: dict[str, int] = {}
        self.self_ns: dict[str, int] = {}
        self.calls: dict[str, int] = {}
        self._stack: list[list[int]] = []  # per active probe: [children's incl, inflation]
        self.inner_ns = 0.0  # the bracket's own cost, inside a probe's reading
        self.outer_ns = 0.0  # what a probe adds to its caller beyond its own reading
        self.active = True

    def wrap(self, label: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        """Return fn with a probe around it."""
        self.incl.setdefault(label, 0)
        self.self_ns.setdefault(label, 0)
        self.calls.setdefault(label, 0)
        stack = self._stack
        clock = time.perf_counter_ns
        probes = self

        def probe(*args: Any, **kwargs: Any) -> Any:
            if not probes.active:
                return fn(*args, **kwargs)
            frame = [0, 0]
            stack.append(frame)
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = clock() - t0
                stack.pop()
                inflation = probes.inner_ns + frame[1]
                incl = elapsed - inflation
                probes.incl[label] += incl
                probes.self_ns[label] += incl - frame[0]
                probes.calls[label] += 1
                if stack:
                    parent = stack[-1]
                    parent[0] += incl
                    parent[1] += inflation + probes.outer_ns

        return probe

    def calibrate(self) -> None:
        """Measure the probes' own cost on a no-op (best of 7 rounds of 20000 calls)."""
        def noop() -> None:
            return None

        probe = self.wrap('_calibration', noop)
        n = 20000
        inner, outer = [], []
        for _ in range(7):
            t0 = time.perf_counter_ns()
            for _ in range(n):
                noop()
            raw = time.perf_counter_ns() - t0
            self.incl['_calibration'] = 0
            t0 = time.perf_counter_ns()
            for _ in range(n):
                probe()
            wrapped = time.perf_counter_ns() - t0
            measured = self.incl['_calibration']
            inner.append((measured - raw) / n)  # what the reading adds to the no-op's cost
            outer.append((wrapped - measured) / n)
        self.inner_ns, self.outer_ns = max(0.0, min(inner)), max(0.0, min(outer))
        for table in (self.incl, self.self_ns, self.calls):
            del table['_calibration']


def _install(probes: Probes) -> Callable[[], None]:
    """Wrap the class- and module-level pieces; return the undo."""
    from unicycle_tracking.core.controller import tracking as core_controller
    from unicycle_tracking.core.controller.monitor import BoundMonitor
    from unicycle_tracking.core.reference.alignment import ReferenceBuffer
    from unicycle_tracking.nodes import tracking_controller as node_module
    from unicycle_tracking.ros.cdr import OdometryCodec

    TC, Core = node_module.TrackingController, core_controller.TrackingCore
    undo: list[Callable[[], None]] = []

    def patch(owner: Any, name: str, label: str, static: bool = False) -> None:
        original = owner.__dict__[name] if isinstance(owner, type) else getattr(owner, name)
        fn = original.__func__ if static else original
        wrapped = probes.wrap(label, fn)
        setattr(owner, name, staticmethod(wrapped) if static else wrapped)
        undo.append(lambda: setattr(owner, name, original))

    patch(TC, '_on_odom', 'odom callback')
    patch(TC, '_on_reference', 'reference callback')
    patch(TC, '_on_accel', 'accel callback')
    patch(TC, '_send', 'send (command and state outputs)')
    patch(TC, '_report_if_changed', 'status check')
    patch(OdometryCodec, 'decode', 'decode odometry (odom, reference)', static=True)
    patch(node_module, 'decode_accel_stamped', 'decode accel')
    patch(Core, 'accept_odometry', 'accept odometry (checks)')
    patch(Core, 'accept_reference_pose', 'accept reference pose (checks, buffer)')
    patch(Core, 'accept_reference_accel', 'accept reference accel (checks, buffer)')
    patch(Core, 'compute', 'compute')
    patch(ReferenceBuffer, 'at', 'alignment (ReferenceBuffer.at)')
    patch(core_controller, 'tracking_error', 'tracking_error')
    patch(core_controller, 'cascade_law', 'cascade_law')
    patch(BoundMonitor, 'update', 'monitor update')

    def restore() -> None:
        for step in reversed(undo):
            step()

    return restore


def _install_instances(probes: Probes, controller: Any) -> None:
    for attr, label in (('cmd_codec', 'encode cmd_vel'), ('error_codec', 'encode error'),
                        ('state_codec', 'encode state')):
        codec = getattr(controller, attr)
        for method in ('encode', 'encode_values'):  # the state codec has both
            if hasattr(codec, method):
                setattr(codec, method, probes.wrap(label, getattr(codec, method)))
    for attr, label in (('cmd_pub', 'publish cmd_vel'), ('error_pub', 'publish error'),
                        ('state_pub', 'publish state')):
        pub = getattr(controller, attr)
        pub.publish = probes.wrap(label, pub.publish)


def _run(kind: str, duration: float) -> dict[str, Any]:
    from unicycle_tracking.ros.runner import NodeStack, private_context
    from unicycle_tracking.nodes.kinematic_plant import KinematicPlant
    from unicycle_tracking.nodes.reference_generator import ReferenceGenerator
    from unicycle_tracking.nodes.tracking_controller import TrackingController

    args = ['--ros-args', '--params-file', str(scenario_file(SCENARIO)),
            '-p', f'duration:={duration}']
    probes = Probes()
    restore: Callable[[], None] = lambda: None  # noqa: E731
    if kind == 'probes':
        probes.calibrate()
        restore = _install(probes)
    profiler = cProfile.Profile() if kind == 'cprofile' else None
    with private_context() as ctx:
        stack = None
        try:
            plant = KinematicPlant(context=ctx, cli_args=args)
            controller = TrackingController(context=ctx, cli_args=[*args, '-p',
                                                                   'autostart:=true'])
            generator = ReferenceGenerator(context=ctx, cli_args=args)
            if kind == 'probes':
                _install_instances(probes, controller)
            stack = NodeStack(ctx, [generator, controller, plant])
            if not stack.spin_until(lambda: bool(plant.lockstep.started), timeout=60.0):
                raise SystemExit(f'profile {kind}: never started')
            # Only the stepping counts (start-up and activation are not per-step work).
            for table in (probes.incl, probes.self_ns, probes.calls):
                for key in table:
                    table[key] = 0
            cpu = time.thread_time()
            wall = time.monotonic()
            if profiler is not None:
                profiler.enable()
            ok = stack.spin_until(lambda: bool(plant.lockstep.finished), timeout=300.0)
            if profiler is not None:
                profiler.disable()
            wall = time.monotonic() - wall
            cpu = time.thread_time() - cpu
            probes.active = False
            if not ok:
                raise SystemExit(f'profile {kind}: stalled at step {plant.lockstep.k}')
        finally:
            if stack is not None:
                stack.close()
            restore()
    steps = plant.lockstep.steps
    out: dict[str, Any] = {'steps': steps, 'steps_per_s': steps / wall,
                           'cpu_us_per_step': 1e6 * cpu / steps}
    if kind == 'probes':
        out['probe_inner_ns'] = probes.inner_ns
        out['probe_outer_ns'] = probes.outer_ns
        out['probes'] = {label: {'calls_per_step': probes.calls[label] / steps,
                                 'incl_us_per_step': probes.incl[label] / steps / 1e3,
                                 'self_us_per_step': probes.self_ns[label] / steps / 1e3}
                         for label in probes.incl}
    if profiler is not None:
        out.update(_cprofile_summary(profiler, steps))
    return out


def _where(func: tuple[str, int, str]) -> str:
    path, line, name = func
    if path == '~':
        return name  # a built-in (C) function
    parts = Path(path).parts
    return f'{"/".join(parts[-2:])}:{line}({name})'


def _cprofile_summary(profiler: cProfile.Profile, steps: int) -> dict[str, Any]:
    stats = pstats.Stats(profiler)
    table: dict[Any, Any] = stats.stats  # type: ignore[attr-defined]
    total = sum(tt for (_, _, tt, _, _) in table.values())
    rows = sorted(table.items(), key=lambda item: item[1][2], reverse=True)
    top = [{'function': _where(func), 'calls_per_step': nc / steps,
            'tottime_us_per_step': 1e6 * tt / steps, 'share': tt / total if total else 0.0,
            'cumtime_us_per_step': 1e6 * ct / steps}
           for func, (_, nc, tt, ct, _) in rows[:20]]
    callbacks = {}
    for func, (_, _, _, ct, _) in table.items():
        if func[0].endswith('tracking_controller.py') and func[2] in (
                '_on_odom', '_on_reference', '_on_accel'):
            callbacks[func[2]] = 1e6 * ct / steps
    under = sum(callbacks.values())
    return {'profiled_us_per_step': 1e6 * total / steps, 'top': top,
            'controller_callbacks_cum_us_per_step': callbacks,
            'controller_share': under * 1e-6 * steps / total if total else 0.0}


def _child(args: argparse.Namespace) -> None:
    runs: dict[str, list[dict[str, Any]]] = {k: [] for k in KINDS}
    for rep in range(args.reps):
        shift = rep % len(KINDS)
        for kind in KINDS[shift:] + KINDS[:shift]:
            runs[kind].append(_run(kind, args.duration))
    emit({'runs': runs})


def _median_table(runs: list[dict[str, Any]]) -> dict[str, dict[str, float]]:
    labels = runs[0]['probes']
    return {label: {key: spread(r['probes'][label][key] for r in runs)['median']
                    for key in ('calls_per_step', 'incl_us_per_step', 'self_us_per_step')}
            for label in labels}


def measure(quick: bool, work: Path) -> dict[str, Any]:
    """Run the profile child; return the per-step breakdown of the controller's work."""
    reps, duration = (1, 20.0) if quick else (3, 30.0)
    child = run_child('hotpath', ['--reps', str(reps), '--duration', str(duration)],
                      env=ros_env(new_domain()), log=work / 'profile.log', timeout=300.0)
    runs = child['runs']
    table = _median_table(runs['probes'])
    controller = sum(table[c]['incl_us_per_step'] for c in CALLBACKS)
    # The cProfile run with the median profiled time stands for the others.
    prof = sorted(runs['cprofile'], key=lambda r: r['profiled_us_per_step'])[
        len(runs['cprofile']) // 2]
    return {
        'scenario': SCENARIO, 'reps': reps, 'duration': duration,
        'plain': {key: spread(r[key] for r in runs['plain'])
                  for key in ('steps_per_s', 'cpu_us_per_step')},
        'probes': {
            'cpu_us_per_step': spread(r['cpu_us_per_step'] for r in runs['probes']),
            'probe_inner_ns': spread(r['probe_inner_ns'] for r in runs['probes'])['median'],
            'probe_outer_ns': spread(r['probe_outer_ns'] for r in runs['probes'])['median'],
            'controller_us_per_step': controller,
            'table': table},
        'cprofile': {
            'cpu_us_per_step': spread(r['cpu_us_per_step'] for r in runs['cprofile']),
            'profiled_us_per_step': prof['profiled_us_per_step'],
            'controller_share': prof['controller_share'],
            'controller_callbacks_cum_us_per_step': prof['controller_callbacks_cum_us_per_step'],
            'top': prof['top']},
    }


# The groups of the table row: label -> probes whose self time they sum.
GROUPS = (
    ('decode', ('decode odometry (odom, reference)', 'decode accel')),
    ('input checks + buffer', ('accept odometry (checks)',
                               'accept reference pose (checks, buffer)',
                               'accept reference accel (checks, buffer)')),
    ('alignment', ('alignment (ReferenceBuffer.at)',)),
    ('error + law', ('tracking_error', 'cascade_law')),
    ('monitor', ('monitor update',)),
    ('compute, rest', ('compute',)),
    ('encode', ('encode cmd_vel', 'encode error', 'encode state')),
    ('publish', ('publish cmd_vel', 'publish error', 'publish state')),
    ('state outputs, rest', ('send (command and state outputs)',)),
    ('status check', ('status check',)),
    ('callbacks, rest', CALLBACKS),
)


def rows(res: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Return (figure, value, target) rows for the results table."""
    p = res['probes']
    t = p['table']
    parts = ', '.join(
        f'{name} {sum(t[label]["self_us_per_step"] for label in labels):.1f}'
        for name, labels in GROUPS)
    top = ', '.join(f'{row["function"]} {row["share"]:.0%}'
                    for row in res['cprofile']['top'][:5])
    return [
        ("5b. controller's own work per lockstep step, one process (timing probes): total; "
         'self time by piece (µs)',
         f'{p["controller_us_per_step"]:.1f} µs of '
         f'{fmt(res["plain"]["cpu_us_per_step"]["median"])} µs executor CPU per step: {parts}',
         'evidence'),
        ("5b. cProfile of the stack, one process: controller callbacks' share of profiled "
         'time; top own-time functions',
         f'{res["cprofile"]["controller_share"]:.0%}; {top}', 'evidence'),
    ]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('--reps', type=int, default=1)
    parser.add_argument('--duration', type=float, default=20.0)
    _child(parser.parse_args())


if __name__ == '__main__':
    main()
