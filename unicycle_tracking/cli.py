"""The `unicycle-tracking` command: a thin argparse layer over the core and the tools."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys
from typing import Callable, Sequence

from .core.errors import CoreError
from .core.metrics import tracking_metrics
from .core.scenario import SHIPPED_SCENARIOS, Scenario, load_scenario
from .core.simulator import simulate_continuous, simulate_sampled

__all__ = ['main']


class UserError(Exception):
    """A mistake in the command line or its inputs: printed as `error: ...`, exit 2."""


def _scenario(args: argparse.Namespace) -> Scenario:
    overrides = {}
    for name in ('dt', 'duration'):
        value = getattr(args, name, None)
        if value is not None:
            overrides[name] = float(value)
    return load_scenario(args.scenario, **overrides)


def cmd_simulate(args: argparse.Namespace) -> int:
    """Run the pure simulator, write the CSV and print a summary."""
    scenario = _scenario(args)
    out = Path(args.out)
    if not out.parent.is_dir():
        raise UserError(f'{out}: the folder {out.parent} does not exist')
    if out.is_dir():
        raise UserError(f'{out}: is a folder; give the CSV file to write')
    if args.continuous:
        result = simulate_continuous(scenario.profile, scenario.gains, scenario.start,
                                     duration=scenario.duration, sample_dt=scenario.dt)
    else:
        result = simulate_sampled(scenario.profile, scenario.gains, scenario.start,
                                  dt=scenario.dt, duration=scenario.duration)
    from .reporting import metrics_lines

    try:
        result.write_csv(out)
    except OSError as exc:
        raise UserError(f'{out}: cannot write the CSV: {exc.strerror}') from exc
    metrics = tracking_metrics(result.t, result.e_x, result.e_y, result.e_theta, result.mu,
                               result.D, result.v, result.omega, s=scenario.bounds().s)
    mode = 'continuous (DOP853)' if args.continuous else f'sampled, dt = {scenario.dt:g} s'
    print(f'{scenario.name}: pure simulation, {mode}, k_e = {scenario.gains.k_e:g}, '
          f'k_mu = {scenario.gains.k_mu:g}')
    print('\n'.join(metrics_lines(metrics)))
    print(f'  wrote {out}')
    return 0


def cmd_bounds(args: argparse.Namespace) -> int:
    """Print the bounds table of a scenario."""
    from .reporting import bounds_data, bounds_table

    data = bounds_data(_scenario(args))
    print(json.dumps(data, indent=2) if args.json else bounds_table(data))
    return 0


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of every subcommand."""
    parser = argparse.ArgumentParser(
        prog='unicycle-tracking',
        description='Exponential trajectory tracking (Petrov & Kralov 2025) for ROS 2.')
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', required=True)
    scenario_help = f'a shipped scenario ({", ".join(SHIPPED_SCENARIOS)}) or a YAML path'

    simulate = sub.add_parser('simulate', help='run the pure simulator (no ROS)')
    simulate.add_argument('scenario', metavar='SCENARIO', help=scenario_help)
    simulate.add_argument('--dt', type=float, help='step (s); default from the scenario')
    simulate.add_argument('--duration', type=float, help='length (s); default from the scenario')
    simulate.add_argument('--continuous', action='store_true',
                          help='integrate the continuous-time loop instead of the sampled one')
    simulate.add_argument('--out', required=True, metavar='FILE.csv', help='CSV to write')
    simulate.set_defaults(func=cmd_simulate)

    bounds = sub.add_parser('bounds', help='print the bounds of Sec. 3.2.4 for a scenario')
    bounds.add_argument('scenario', metavar='SCENARIO', help=scenario_help)
    bounds.add_argument('--json', action='store_true', help='machine-readable output')
    bounds.set_defaults(func=cmd_bounds)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of `unicycle-tracking`; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(sys.argv[1:] if argv is None else list(argv))
    func: Callable[[argparse.Namespace], int] = args.func
    try:
        return func(args)
    except (UserError, CoreError) as exc:
        print(f'error: {exc}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('interrupted', file=sys.stderr)
        return 130


if __name__ == '__main__':
    sys.exit(main())
