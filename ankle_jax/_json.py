"""Canonical JSON for metadata and fingerprints (numpy scalars and arrays, non-finite floats)."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def jsonable(x: Any) -> Any:
    """Plain-Python, JSON-safe copy: arrays to lists, numpy scalars to Python, inf/nan to strings."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        x = float(x)
        return x if math.isfinite(x) else ("inf" if x > 0 else "-inf" if x < 0 else "nan")
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def json_number(x) -> float | bool | None:
    """One number for a command's JSON output: a float, inf and nan as None (null); bools stay bools."""
    if isinstance(x, bool):
        return x
    x = float(x)
    return x if math.isfinite(x) else None


def dumps(x: Any) -> str:
    """Sorted-key JSON of ``jsonable(x)``: equal inputs give equal strings (fingerprints)."""
    return json.dumps(jsonable(x), sort_keys=True)
