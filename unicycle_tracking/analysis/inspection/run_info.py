"""run.json: what `unicycle-tracking run` wrote beside the bag (gains, topics, namespace)."""

from __future__ import annotations

import contextlib
import json
from pathlib import Path
from typing import Any

from ...core.errors import CoreError
from ...core.naming import ROOT, check_namespace
from .errors import InspectError

__all__ = ['load_run_json', 'read_run_info', 'recorded_namespace', 'run_info_path']


def run_info_path(bag: Path) -> Path:
    """Return where `unicycle-tracking run` keeps run.json for a bag folder."""
    return bag.parent / f'{bag.name}.logs' / 'run.json'


def recorded_namespace(bag: Path) -> str:
    """Return the namespace a `run` recorded in its run.json (the root without one)."""
    with contextlib.suppress(OSError, UnicodeDecodeError, json.JSONDecodeError,
                             AttributeError, CoreError):
        return check_namespace(str(json.loads(
            run_info_path(bag).read_text(encoding='utf-8')).get('namespace') or '/'))
    return ROOT


def load_run_json(path: Path) -> Any:
    """Parse a run.json: a regular file of at most 1 MiB; InspectError naming the problem."""
    from ...core.textfiles import SCENARIO_FILE_LIMIT, read_bounded

    data = read_bounded(path, limit=SCENARIO_FILE_LIMIT, what='run.json', error=InspectError)
    try:
        return json.loads(data.decode('utf-8'))
    except (UnicodeDecodeError, json.JSONDecodeError, RecursionError) as exc:
        # RecursionError: nesting deeper than the interpreter's stack (a hostile file).
        problem = 'nested too deep' if isinstance(exc, RecursionError) else exc
        raise InspectError(f'{path}: cannot read run.json: {problem}') from None


def read_run_info(path: Path) -> dict[str, Any]:
    """Return a run.json that has gains; InspectError if it has none."""
    info = load_run_json(path)
    if not isinstance(info, dict) or not isinstance(info.get('gains'), dict):
        raise InspectError(f'{path}: run.json has no gains')
    return info
