"""Where the lockstep stack's time goes: the stack with one cost removed at a time.

Evidence for the report, not a target: each variant removes one piece of per-step work by
patching the nodes inside the benchmark's processes only (the package is not changed), and
runs interleaved with the unchanged stack (and, in one process, the floor with the same
outputs of bench/lockstep.py). In one process:
- `with_controller_clock_sub`: the controller with `use_sim_time:=true`, i.e. with the rclpy
  TimeSource /clock subscription it had before it took its lockstep time from the odometry
  stamps (docs/time_and_alignment.md): a DDS delivery, an executor event and a Clock message
  object per step. Its "saving" is negative: the cost that change removed. (No node of the stack
  sets use_sim_time in lockstep now.)
- `no_state`: publish_state:=false (no tracking/error, tracking/state per step);
- `no_status`: no per-step status check for the diagnostics;
- `cached_reference`: the reference samples precomputed (no profile evaluation per step);
- `all`: every removal at once.
As three processes: `base`, `with_controller_clock_sub`.
The cost of a piece is the CPU per step it saves: the executor thread's in one process, all
processes' as processes (steadier here than wall-clock rates, which are reported too).
"""

from __future__ import annotations

import argparse
from pathlib import Path
import time
from typing import Any

from bench.common import (
    emit, executable, fmt, new_domain, ros_env, run_child, scenario_file, spread, time_left)

VARIANTS = ('base', 'with_controller_clock_sub', 'no_state', 'no_status', 'cached_reference',
            'all', 'floor')
# The nodes that get use_sim_time:=true in each three-process variant.
PROCESS_VARIANTS = {'base': (), 'with_controller_clock_sub': ('tracking_controller',)}
REMOVALS = {
    'no_state': {'state'}, 'no_status': {'status'}, 'cached_reference': {'reference'},
    'all': {'state', 'status', 'reference'},
}


def _run(variant: str, duration: float) -> dict[str, float]:
    from bench.rosnodes import TrivialController, TrivialReference
    from unicycle_tracking.ros.runner import NodeStack, private_context
    from unicycle_tracking.nodes.kinematic_plant import KinematicPlant
    from unicycle_tracking.nodes.reference_generator import ReferenceGenerator
    from unicycle_tracking.nodes.tracking_controller import TrackingController

    removed = REMOVALS.get(variant, set())
    args = ['--ros-args', '--params-file', str(scenario_file('curvilinear')),
            '-p', f'duration:={duration}']
    clock = ['-p', 'use_sim_time:=true'] if variant == 'with_controller_clock_sub' else []
    with private_context() as ctx:
        plant = KinematicPlant(context=ctx, cli_args=args)
        if variant == 'floor':
            nodes: list[Any] = [TrivialReference(context=ctx),
                                TrivialController(with_reference=True, outputs=True,
                                                  context=ctx)]
        else:
            state = 'false' if 'state' in removed else 'true'
            generator = ReferenceGenerator(context=ctx, cli_args=args)
            controller = TrackingController(context=ctx, cli_args=[
                *args, '-p', 'autostart:=true', '-p', f'publish_state:={state}', *clock])
            nodes = [generator, controller]
            if 'status' in removed:
                controller._report_if_changed = lambda: None  # type: ignore[method-assign]
            if 'reference' in removed:
                steps = round(duration / 0.01)
                table = {round(k * 0.01 * 1e9): generator.profile.sample(k * 0.01)
                         for k in range(steps + 1)}

                class Cached:
                    @staticmethod
                    def sample(t: float) -> Any:
                        return table[round(t * 1e9)]

                generator.profile = Cached()  # type: ignore[assignment]
        stack = NodeStack(ctx, [*nodes, plant])
        times: dict[str, float] = {}

        def done() -> bool:
            if 'start' not in times and plant.lockstep.started:
                times['start'] = time.monotonic()
            return bool(plant.lockstep.finished)

        try:
            if not stack.spin_until(lambda: bool(plant.lockstep.started), timeout=60.0):
                raise SystemExit(f'ablation {variant}: never started')
            cpu = time.thread_time()
            if not stack.spin_until(done, timeout=120.0):
                raise SystemExit(f'ablation {variant}: stalled at step {plant.lockstep.k}')
            end = time.monotonic()
            cpu = time.thread_time() - cpu
        finally:
            stack.close()
    return {'steps_per_s': plant.lockstep.steps / (end - times['start']),
            'cpu_us_per_step': 1e6 * cpu / plant.lockstep.steps}


def _child(args: argparse.Namespace) -> None:
    runs: dict[str, list[dict[str, float]]] = {v: [] for v in VARIANTS}
    for rep in range(args.reps):
        shift = rep % len(VARIANTS)
        for variant in VARIANTS[shift:] + VARIANTS[:shift]:
            runs[variant].append(_run(variant, args.duration))
    emit({'runs': runs})


def _processes(variant: str, duration: float, work: Path, tag: str) -> dict[str, Any]:
    from bench.lockstep import run_processes

    params = ['--ros-args', '--params-file', str(scenario_file('curvilinear')), '-p',
              f'duration:={duration}']
    patched = PROCESS_VARIANTS[variant]

    def argv(name: str) -> list[str]:
        return [str(executable(name)), *params,
                *(['-p', 'use_sim_time:=true'] if name in patched else [])]

    argvs = {'reference_generator': argv('reference_generator'),
             'tracking_controller': [*argv('tracking_controller'), '-p', 'autostart:=true'],
             'kinematic_plant': argv('kinematic_plant')}
    return run_processes(argvs, ros_env(new_domain()), work, tag)


def _summary(runs: dict[str, list[dict[str, Any]]]) -> dict[str, Any]:
    """Steps/s and CPU per step of each variant, and what removing its piece saves.

    The saving is taken on the CPU time per step (the executor thread's in one process, all
    processes' as processes), which is far steadier here than the wall-clock rate.
    """
    base_cpu = spread(r['cpu_us_per_step'] for r in runs['base'])['median']
    out = {}
    for variant, values in runs.items():
        cpu = spread(r['cpu_us_per_step'] for r in values)
        out[variant] = {
            'steps_per_s': spread(r['steps_per_s'] for r in values),
            'cpu_us_per_step': cpu,
            'saves_cpu_us_per_step': base_cpu - cpu['median'],
            # Paired with the base run of the same repetition.
            'speedup': spread(v['steps_per_s'] / b['steps_per_s']
                              for v, b in zip(values, runs['base']))}
    return out


def measure(quick: bool, work: Path) -> dict[str, Any]:
    """Run the ablation in one process and as processes; return steps/s and per-step costs."""
    reps, duration, proc_reps = (2, 10.0, 1) if quick else (5, 10.0, 4)
    child = run_child('ablation', ['--reps', str(reps), '--duration', str(duration)],
                      env=ros_env(new_domain()), log=work / 'ablation.log', timeout=300.0)
    runs: dict[str, list[dict[str, Any]]] = {v: [] for v in PROCESS_VARIANTS}
    names = list(PROCESS_VARIANTS)
    for rep in range(proc_reps):
        if rep > 0 and time_left() < 150.0:
            break  # keep the suite within its time; fewer repetitions then
        shift = rep % len(names)
        for variant in names[shift:] + names[:shift]:
            runs[variant].append(_processes(variant, 10.0, work, f'ablation-{variant}-{rep}'))
    procs = _summary(runs)
    for variant, rs in runs.items():
        procs[variant]['cpu_us_per_step_by_process'] = [r['cpu_us_per_step_by_process']
                                                        for r in rs]
    return {'reps': reps, 'duration': duration, 'variants': _summary(child['runs']),
            'processes': {'reps': len(runs['base']), 'duration': 10.0, 'variants': procs}}


def rows(res: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Return (figure, value, target) rows for the results table."""
    v = res['variants']
    parts = ', '.join(
        f'{name} {fmt(v[name]["saves_cpu_us_per_step"], 2)} µs'
        for name in VARIANTS if name not in ('base', 'floor'))
    p = res['processes']['variants']
    procs = ', '.join(f'{name} {fmt(p[name]["cpu_us_per_step"]["median"])} µs, '
                      f'{fmt(p[name]["steps_per_s"]["median"])} steps/s '
                      f'(×{p[name]["speedup"]["median"]:.2f})'
                      for name in PROCESS_VARIANTS)
    return [("5. where the stack's step goes, one process: executor CPU saved per step by "
             'removing one piece',
             f'base {fmt(v["base"]["cpu_us_per_step"]["median"])} µs/step '
             f'({fmt(v["base"]["steps_per_s"]["median"])} steps/s); {parts}; floor '
             f'{fmt(v["floor"]["cpu_us_per_step"]["median"])} µs/step', 'evidence'),
            ('5. three processes, the controller without (base) and with its former TimeSource '
             '/clock subscription: CPU of all processes per step, steps/s (paired ×)', procs,
             'evidence')]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('--reps', type=int, default=3)
    parser.add_argument('--duration', type=float, default=10.0)
    _child(parser.parse_args())


if __name__ == '__main__':
    main()
