"""`unicycle-tracking reproduce`: the paper's Sec. 4 through the node stack, claim by claim.

Each of the four scenarios (4.1 curvilinear, 4.2 Test 1 and Test 2, 4.3 spiral) is run
through the node stack by the orchestrator in lockstep sim time and recorded to
`DIR/bags/<scenario>`; every bag is then inspected (e, mu, alpha, D recomputed from the
recorded poses) and drawn to `DIR/figures/<scenario>/`. `DIR/REPORT.md` gives, for each of
the paper's claims, its words or number, the measured value and a verdict (agrees, partly,
disagrees, or inconclusive when a --quick run is too short to tell); `DIR/reproduce.json`
holds the same as data, with every inspection.

The bound numbers (and the bounds drawn) are those of the shipped scenarios over their full
duration, whatever the length of the run: the envelope of the reference depends on it.

Beyond the paper's own figures, two more sections test its comparative claims:
- the laws compared (analysis.compare, pure simulator: the lockstep stack equals it to
  1e-9 m, see the tests): on the 4.3 spiral the cascade law beside the linear cascaded law
  of Panteley et al. (1998) at matched gains, a comparison of the same kind as the paper's
  with its ref. [26], not a reproduction of [26]; and on the straight lines of Test 1 and
  Test 2 all three laws, where linear_cascade (which needs a persistently exciting omega_r)
  does not converge;
- the region of attraction measured (analysis.roa) for the four scenarios, against the
  analytic bounds (54), (55), and whether Test 2's region is more than twice Test 1's.
Their claims are in `beyond` of reproduce.json, apart from the paper's Sec. 4 claims.

reproduce() runs these steps in order, each in a module of its own: `stack` (the runs
through the node stack), `paper_claims` (Sec. 4), `beyond` (the laws compared, the regions
of attraction) and `writer` (REPORT.md and reproduce.json); `result` holds the scenarios,
Claim and ReproduceResult; numbers are written by analysis.text.
"""

from __future__ import annotations

from pathlib import Path
import time
from typing import Callable

from ...core.params.scenario import load_scenario
from ..inspection import inspect_bag
from ..report import bounds_data
from .beyond import evaluate_beyond, run_comparisons, run_regions
from ..text import when
from .paper_claims import evaluate_claims
from .result import FULL_DURATION, QUICK_DURATION, SCENARIOS, ReproduceError, ReproduceResult
from .stack import run_all
from .writer import write_report

__all__ = ['reproduce', 'summary_lines']


def reproduce(out_dir: str | Path, *, quick: bool = False, jobs: int | None = None,
              progress: Callable[[str], None] | None = None,
              beyond: bool = True) -> ReproduceResult:
    """Run, inspect and draw the four scenarios; write DIR/REPORT.md; return the result.

    jobs runs are made at a time, each in a process of its own (default: all four with
    --quick, whose runs are mostly start-up, else 2); the orchestrator's output of each run
    is in DIR/logs/<scenario>.txt. progress receives one line per step. beyond: also the
    sections beyond the paper (the laws compared, the regions of attraction).
    """
    from ..plots import plot_run

    say = progress or (lambda line: None)
    out = Path(out_dir)
    bags = out / 'bags'
    if bags.exists() and any(bags.iterdir()):
        raise ReproduceError(f'{out}: holds bags of an earlier reproduction; give another '
                             f'--out or remove {bags}')
    try:
        for folder in (bags, out / 'figures', out / 'logs'):
            folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ReproduceError(f'{out}: cannot create the folder: {exc.strerror}') from None
    if jobs is None:
        jobs = len(SCENARIOS) if quick else 2
    durations = QUICK_DURATION if quick else FULL_DURATION
    scenarios = {name: load_scenario(name) for name in SCENARIOS}
    bounds = {name: bounds_data(sc) for name, sc in scenarios.items()}
    result = ReproduceResult(out_dir=out, report=out / 'REPORT.md', claims=[],
                             inspections={}, figures={}, quick=quick)
    started = time.monotonic()
    runs = run_all(list(SCENARIOS), bags.resolve(), durations, out / 'logs', jobs, say)
    for name in SCENARIOS:
        bag, result.wall[name] = runs[name]
        insp = inspect_bag(bag)
        result.inspections[name] = insp
        rows = {row['key']: row for row in bounds[name]['rows']}
        written = plot_run(insp.run.result, out / 'figures' / name, title=insp.title,
                           s=rows['s']['printed'], mu_bound=rows['mu0']['printed'])
        result.figures[name] = {fig: path for fig, (path, _) in written.items()}
        m = insp.metrics
        say(f'{name}: {m.samples} samples over {m.duration:g} s; ||e|| < 5 cm from '
            f'{when(m.settle_5cm)}, < 1 cm from {when(m.settle_1cm)}')
    result.claims = evaluate_claims(result.inspections, bounds)
    if beyond:
        say('the laws compared (pure simulator)')
        result.comparisons, figures = run_comparisons(out)
        result.beyond_figures.update(figures)
        result.roa, figures = run_regions(out, quick=quick, say=say)
        result.beyond_figures.update(figures)
        result.beyond = evaluate_beyond(result.comparisons, result.roa)
    result.total_wall = time.monotonic() - started
    write_report(out, result, bounds)
    return result


def summary_lines(result: ReproduceResult) -> list[str]:
    """Return one line per claim, for the command line."""
    claims = [*result.claims, *result.beyond]
    width = max(len(c.key) for c in claims)
    lines = [f'  {c.verdict:<12} {c.key:<{width}}  {c.measured}' for c in claims]
    return lines + [f'wrote {result.report} ({result.total_wall:.1f} s)']
