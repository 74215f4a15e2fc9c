"""JSON for the command line's --json outputs: strict JSON, with nan and inf as null.

Python's json writes NaN and Infinity, which are not JSON (jq, JavaScript and strict parsers
reject them); a diverged run or a baseline's undefined bound produces them.
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ['dumps', 'plain']


def plain(value: Any) -> Any:
    """Return value as plain JSON data (floats, not numpy; nan/inf as null)."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value) if math.isfinite(value) else None
    return value


def dumps(value: Any) -> str:
    """Return value as indented, strict JSON (nan and inf as null)."""
    return json.dumps(plain(value), indent=2, allow_nan=False)
