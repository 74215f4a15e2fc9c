"""5. Lockstep throughput of the full stack, against trivial-law lockstep loops (the floors).

Variants, all with the real kinematic_plant at dt = 0.01 (the curvilinear scenario):
- `stack`: reference_generator + tracking_controller (autostart) + kinematic_plant;
- `floor_outputs`: the same message flow and the same outputs with nodes that do nothing
  (bench/rosnodes.py): a trivial reference (answers /clock k with a constant reference and
  accel at k) and a trivial controller (answers when odom, reference and accel of k are in,
  with a constant command, and publishes constant tracking/error and tracking/state stamped
  k, as the controller does every step). The stack's ratio to it compares like with like;
- `floor`: the same without the state outputs (the control loop's messages only);
- `floor_pair`: plant <-> trivial controller alone (it answers odom k at once; it listens to
  /clock only so that the plant sees a peer there).
Each variant runs as separate processes (the installed executables for the real nodes) and
as nodes on one EventsExecutor in one process, repetitions interleaved in rotating order.
Steps/s is the plant's steps from its first step to 'lockstep: finished' (its log stamps for
processes, the steady clock in one process); real-time factor = steps dt / wall.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import re
import sys
import time
from typing import Any

from bench.common import (
    Proc, emit, executable, fmt, fmt_spread, log_times, new_domain, ros_env, run_child,
    scenario_file, spread, wait_for)

SCENARIO = 'curvilinear'
DT = 0.01
# Targets (issue 14): steps/s of the stack, and its ratio to the floor with the same outputs.
INPROC_MIN = 8000
PROCESSES_MIN = 1400
RATIO_MIN = 0.8
VARIANTS = ('stack', 'floor_outputs', 'floor', 'floor_pair')
FLOORS = VARIANTS[1:]


def _params(duration: float) -> list[str]:
    return ['--params-file', str(scenario_file(SCENARIO)), '-p', f'duration:={duration}']


# --- the child: all nodes in one process ----------------------------------------------------

def _inproc(variant: str, duration: float) -> dict[str, float]:
    from bench.rosnodes import TrivialController, TrivialReference
    from unicycle_tracking.ros.runner import NodeStack, private_context
    from unicycle_tracking.nodes.kinematic_plant import KinematicPlant
    from unicycle_tracking.nodes.reference_generator import ReferenceGenerator
    from unicycle_tracking.nodes.tracking_controller import TrackingController

    args = ['--ros-args', *_params(duration)]
    with private_context() as ctx:
        plant = KinematicPlant(context=ctx, cli_args=args)
        nodes: list[Any]
        if variant == 'stack':
            nodes = [ReferenceGenerator(context=ctx, cli_args=args),
                     TrackingController(context=ctx, cli_args=[*args, '-p', 'autostart:=true'])]
        elif variant in ('floor', 'floor_outputs'):
            nodes = [TrivialReference(context=ctx),
                     TrivialController(with_reference=True,
                                       outputs=variant == 'floor_outputs', context=ctx)]
        else:
            nodes = [TrivialController(with_reference=False, context=ctx)]
        stack = NodeStack(ctx, [*nodes, plant])
        times: dict[str, float] = {}

        def done() -> bool:
            if 'start' not in times and plant.lockstep.started:
                times['start'] = time.monotonic()
            return plant.lockstep.finished

        try:
            if not stack.spin_until(lambda: bool(plant.lockstep.started), timeout=60.0):
                raise SystemExit(f'lockstep {variant}: never started')
            cpu = time.thread_time()
            if not stack.spin_until(done, timeout=120.0):
                raise SystemExit(f'lockstep {variant}: stalled at step {plant.lockstep.k}')
            end = time.monotonic()
            cpu = time.thread_time() - cpu
        finally:
            stack.close()
    wall = end - times['start']
    steps = plant.lockstep.steps
    return {'steps': steps, 'wall_s': wall, 'steps_per_s': steps / wall,
            'rtf': steps * DT / wall, 'cpu_us_per_step': 1e6 * cpu / steps}


def _child(args: argparse.Namespace) -> None:
    runs: dict[str, list[dict[str, float]]] = {v: [] for v in VARIANTS}
    for rep in range(args.reps):
        shift = rep % len(VARIANTS)
        for variant in VARIANTS[shift:] + VARIANTS[:shift]:
            runs[variant].append(_inproc(variant, args.duration))
    emit({'runs': runs})


# --- the driver: processes --------------------------------------------------------------------

def run_processes(argvs: dict[str, list[str]], env: dict[str, str], work: Path, tag: str
                  ) -> dict[str, Any]:
    """Start the processes (the plant, key 'kinematic_plant', last); time its stepping.

    Returns steps, wall time, steps/s, real-time factor, and the CPU time every process
    spent while the plant stepped (from /proc/<pid>/stat, read when its log shows the
    first and the last step: within a poll of 10 ms).
    """
    procs = {name: Proc(argv, env, work / f'{tag}-{name}.log') for name, argv in argvs.items()}
    plant = procs['kinematic_plant']
    try:
        if not wait_for(lambda: 'lockstep: starting' in plant.text(), 60.0, period=0.01):
            raise RuntimeError(f'{tag}: the plant never started; see {plant.log}')
        cpu0 = {name: p.cpu_seconds() for name, p in procs.items()}
        if not wait_for(lambda: 'lockstep: finished' in plant.text(), 120.0, period=0.01):
            raise RuntimeError(f'{tag}: the plant did not finish; see {plant.log}')
        cpu1 = {name: p.cpu_seconds() for name, p in procs.items()}
    finally:
        for proc in procs.values():
            proc.stop()
    text = plant.text()
    (t0, _), = log_times(text, r'^lockstep: starting')[:1]
    (t1, last), = log_times(text, r'^lockstep: finished at step')[:1]
    found = re.search(r'finished at step (\d+)', last)
    if found is None:
        raise RuntimeError(f"{tag}: no step count in the plant's line {last!r}")
    steps = int(found.group(1))
    wall = t1 - t0
    cpu = {name: 1e6 * (cpu1[name] - cpu0[name]) / steps for name in procs}
    return {'steps': steps, 'wall_s': wall, 'steps_per_s': steps / wall, 'rtf': steps * DT / wall,
            'cpu_us_per_step': sum(cpu.values()), 'cpu_us_per_step_by_process': cpu}


def _processes(variant: str, duration: float, work: Path, tag: str) -> dict[str, Any]:
    params = ['--ros-args', *_params(duration)]
    py = [sys.executable, '-m', 'bench.rosnodes']
    argvs: dict[str, list[str]] = {}
    if variant == 'stack':
        argvs['reference_generator'] = [str(executable('reference_generator')), *params]
        argvs['tracking_controller'] = [str(executable('tracking_controller')), *params, '-p',
                                        'autostart:=true']
    elif variant in ('floor', 'floor_outputs'):
        argvs['trivial_reference'] = [*py, 'trivial_reference']
        argvs['trivial_controller'] = [*py, 'trivial_controller' + (
            '_outputs' if variant == 'floor_outputs' else '')]
    else:
        argvs['trivial_controller'] = [*py, 'trivial_controller_alone']
    argvs['kinematic_plant'] = [str(executable('kinematic_plant')), *params]
    return run_processes(argvs, ros_env(new_domain()), work, tag)


def measure(quick: bool, work: Path) -> dict[str, Any]:
    """Measure every variant in one process and as processes; return the figures."""
    # Eight repetitions, so that a mode one run in four falls in shows (issue 25's slow
    # mode: 2 of 5 were at a sixth of the rest); quick: two of each.
    duration_inproc, duration_procs, reps, proc_reps = \
        (10.0, 10.0, 2, 2) if quick else (30.0, 10.0, 8, 8)
    out: dict[str, Any] = {'scenario': SCENARIO, 'dt': DT, 'reps': reps,
                           'reps_processes': proc_reps,
                           'duration_inproc': duration_inproc,
                           'duration_processes': duration_procs}
    child = run_child('lockstep', ['--reps', str(reps), '--duration', str(duration_inproc)],
                      env=ros_env(new_domain()), log=work / 'lockstep-inproc.log', timeout=300.0)
    procs: dict[str, list[dict[str, Any]]] = {v: [] for v in VARIANTS}
    for rep in range(proc_reps):
        shift = rep % len(VARIANTS)
        for variant in VARIANTS[shift:] + VARIANTS[:shift]:
            procs[variant].append(_processes(variant, duration_procs, work,
                                             f'lockstep-{variant}-{rep}'))
    for layout, runs in (('inproc', child['runs']), ('processes', procs)):
        figures: dict[str, Any] = {}
        for variant in VARIANTS:
            figures[variant] = {
                'steps_per_s': spread(r['steps_per_s'] for r in runs[variant]),
                'rtf': spread(r['rtf'] for r in runs[variant]),
                'cpu_us_per_step': spread(r['cpu_us_per_step'] for r in runs[variant]),
                'steps': runs[variant][0]['steps'], 'runs': runs[variant]}
        # The ratio of the medians; the ratios within each repetition (whose variants ran
        # back to back) give the range.
        for floor in FLOORS:
            paired = spread(s['steps_per_s'] / f['steps_per_s']
                            for s, f in zip(runs['stack'], runs[floor]))
            figures[f'ratio_to_{floor}'] = {
                'of_medians': figures['stack']['steps_per_s']['median']
                / figures[floor]['steps_per_s']['median'],
                'paired': paired}
        figures['floor_cpu_share_of_stack'] = (
            figures['floor_outputs']['cpu_us_per_step']['median']
            / figures['stack']['cpu_us_per_step']['median'])
        out[layout] = figures
    s_in = out['inproc']['stack']['steps_per_s']['median']
    s_pr = out['processes']['stack']['steps_per_s']['median']
    # The ratio target is against the floor with the same outputs (issue 14).
    out['target'] = {'ratio_min': RATIO_MIN, 'ratio_against': 'floor_outputs',
                     'inproc_steps_per_s_min': INPROC_MIN,
                     'processes_steps_per_s_min': PROCESSES_MIN}
    out['met'] = {
        'inproc_ratio': out['inproc']['ratio_to_floor_outputs']['of_medians'] >= RATIO_MIN,
        'processes_ratio':
            out['processes']['ratio_to_floor_outputs']['of_medians'] >= RATIO_MIN,
        'inproc_absolute': s_in >= INPROC_MIN, 'processes_absolute': s_pr >= PROCESSES_MIN}
    return out


def rows(res: dict[str, Any]) -> list[tuple[str, str, str]]:
    """Return (figure, value, target) rows for the results table."""
    result = []
    for layout, label, minimum in (('inproc', 'one process', INPROC_MIN),
                                   ('processes', 'three processes', PROCESSES_MIN)):
        r = res[layout]
        st = r['stack']
        cpu = 'CPU of the executor thread' if layout == 'inproc' else 'CPU of all processes'
        result.append((
            f'5. lockstep {label}: {cpu} per step, stack / floor with the same outputs '
            '/ same-flow floor',
            f'{fmt(st["cpu_us_per_step"]["median"])} / '
            f'{fmt(r["floor_outputs"]["cpu_us_per_step"]["median"])} / '
            f'{fmt(r["floor"]["cpu_us_per_step"]["median"])} µs', ''))
        result.append((
            f'5. lockstep stack, {label}: steps/s (real-time factor)',
            f'{fmt_spread(st["steps_per_s"])} (×{fmt(st["rtf"]["median"])})',
            f'≥ {minimum}: {"met" if st["steps_per_s"]["median"] >= minimum else "MISSED"}'))
        result.append((
            f'5. trivial lockstep, {label}: same flow and outputs / same flow / plant ↔ '
            'controller only, steps/s',
            f'{fmt_spread(r["floor_outputs"]["steps_per_s"])} / '
            f'{fmt_spread(r["floor"]["steps_per_s"])} / '
            f'{fmt_spread(r["floor_pair"]["steps_per_s"])}', ''))
        runs = st['steps_per_s']
        every = ', '.join(fmt(v) for v in runs['values'])
        low = [v for v in runs['values'] if v < 0.5 * runs['median']]
        result.append((
            f'5. lockstep stack, {label}: every repetition, steps/s (minimum)',
            f'{every} ({fmt(runs["min"])})',
            f'none < 0.5 × median: {"met" if not low else f"MISSED ({len(low)})"}'))
        ratio = r['ratio_to_floor_outputs']
        paired = ratio['paired']
        same_flow = r['ratio_to_floor']
        result.append((
            f'5. stack / trivial with the same outputs, {label}: ratio of medians '
            '(per-repetition range); vs the same-flow floor; vs plant ↔ controller only',
            f'{ratio["of_medians"]:.2f} ({paired["min"]:.2f}–{paired["max"]:.2f}); '
            f'{same_flow["of_medians"]:.2f} ({same_flow["paired"]["min"]:.2f}–'
            f'{same_flow["paired"]["max"]:.2f}); '
            f'{r["ratio_to_floor_pair"]["of_medians"]:.2f}',
            f'≥ {RATIO_MIN:.2f}: {"met" if ratio["of_medians"] >= RATIO_MIN else "MISSED"}; '
            f'each repetition: {"met" if paired["min"] >= RATIO_MIN else "MISSED"}'))
    return result


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('--reps', type=int, default=3)
    parser.add_argument('--duration', type=float, default=30.0)
    _child(parser.parse_args())


if __name__ == '__main__':
    main()
