"""JSON output of results that hold numpy values: one conversion for every layer (CLI commands, processes that
write statistics files, the bridge's tools), so none of them imports the CLI to print a result."""

from __future__ import annotations

import json
from typing import Any

import numpy as np


def to_jsonable(x: Any) -> Any:
    """Convert numpy scalars/arrays (nested in dicts/lists/tuples) to plain JSON types."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, np.floating):
        return float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout (one line)."""
    print(json.dumps(to_jsonable(obj)))
