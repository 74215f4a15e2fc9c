"""`unicycle-tracking inspect`: the metrics, bounds and loop health of a recorded run.

A bag recorded by this stack, or one that holds only the reference, odometry and cmd_vel
(a real robot), is read by `analysis.load_run`, which recomputes e, mu, alpha and D from the
poses with the core; the numbers are the same either way. The gains come from
`<bag>.logs/run.json` beside the bag (written by `unicycle-tracking run`), else from a
scenario (`--scenario NAME|PATH`) or from `--k-e`/`--k-mu`; explicit flags win over run.json.
The JSON (`inspect_bag(...).as_dict()`, `inspect --json`) is specified in docs/inspect_json.md.

One module per concern: locate (finding the bag, salvaging an unfinished one), run_info
(run.json), gains (where the gains come from), topics (topic discovery), measure (the
inspection), health (loop health), run_warnings (the warnings), table (the text table).
"""

from __future__ import annotations

from ...core.law.bounds import DEFAULT_Q1_FACTOR
from .errors import InspectError, SeveralRobotsError
from .gains import GainSource, resolve_gains
from .health import LatencyStats, LockstepHealth, LoopHealth
from .locate import locate_bag
from .measure import SCHEMA_VERSION, Inspection, inspect_bag, session_summary
from .run_info import recorded_namespace, run_info_path
from .table import format_table
from .topics import find_topics

__all__ = [
    'DEFAULT_Q1_FACTOR',
    'SCHEMA_VERSION',
    'GainSource',
    'InspectError',
    'Inspection',
    'LatencyStats',
    'LockstepHealth',
    'LoopHealth',
    'SeveralRobotsError',
    'find_topics',
    'format_table',
    'inspect_bag',
    'locate_bag',
    'recorded_namespace',
    'resolve_gains',
    'run_info_path',
    'session_summary',
]
