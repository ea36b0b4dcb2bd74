"""Plain-JSON conversion of the dicts that travel with analyses, sequences and reports."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["json_default", "jsonable"]


def json_default(o: Any) -> Any:
    """``json.dumps(default=...)`` hook: numpy values, paths, sets, ``to_json`` objects.

    Anything else becomes its ``repr`` so odd metadata never makes a write fail.
    """
    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    if isinstance(o, (set, frozenset)):
        return sorted(o)
    if hasattr(o, "to_json"):
        return o.to_json()
    return repr(o)


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON types (dicts, lists, str, int, float, bool, None)."""
    return json.loads(json.dumps(value, default=json_default))
