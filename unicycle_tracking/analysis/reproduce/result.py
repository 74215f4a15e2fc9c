"""The reproduction's terms: its scenarios and their durations, a claim, the result, the error."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ...core.errors import CoreError
from ..inspection import Inspection

__all__ = ['FULL_DURATION', 'QUICK_DURATION', 'SCENARIOS', 'SECTIONS', 'VERDICTS', 'Claim',
           'ReproduceError', 'ReproduceResult']

SCENARIOS = ('curvilinear', 'straight_test1', 'straight_test2', 'spiral_comparative')
SECTIONS = {'curvilinear': '4.1', 'straight_test1': '4.2 Test 1',
            'straight_test2': '4.2 Test 2', 'spiral_comparative': '4.3'}
# None: the scenario's own duration (20, 20, 40 and 15 s).
FULL_DURATION: dict[str, float | None] = {name: None for name in SCENARIOS}
# Quick: long enough for the start-up claims (the first 3 s of 4.1) and 4.3's settling.
QUICK_DURATION: dict[str, float | None] = {
    'curvilinear': 3.0, 'straight_test1': 2.0, 'straight_test2': 2.0,
    'spiral_comparative': 5.0}
VERDICTS = ('agrees', 'partly', 'disagrees', 'inconclusive')
BOUND_KEYS = (('s', 's', 'm'), ('e0', '||e(t0)||', 'm'), ('mu0', '|mu(t0)|', 'rad'),
              ('alpha_max', 'alpha_max', 'rad'), ('e_theta0', '|e_theta(t0)|', 'rad'))


class ReproduceError(CoreError):
    """A run of the reproduction failed, or its output folder cannot be used."""


@dataclass(frozen=True)
class Claim:
    """One claim of the paper, what we measured, and whether they agree."""

    key: str
    section: str
    claim: str
    paper: str
    criterion: str
    measured: str
    verdict: str
    note: str = ''


@dataclass
class ReproduceResult:
    """What reproduce() produced."""

    out_dir: Path
    report: Path
    claims: list[Claim]
    inspections: dict[str, Inspection]
    figures: dict[str, dict[str, Path]]
    wall: dict[str, float] = field(default_factory=dict)
    total_wall: float = 0.0
    quick: bool = False
    beyond: list[Claim] = field(default_factory=list)
    comparisons: dict[str, Any] = field(default_factory=dict)
    roa: dict[str, Any] = field(default_factory=dict)
    beyond_figures: dict[str, dict[str, Path]] = field(default_factory=dict)
