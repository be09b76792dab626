"""Helpers shared by the CLI subcommands: the one-line-error parser, number-list parsing and JSON output."""

from __future__ import annotations

import argparse
import json
import math
import re
import sys
from typing import Any, Sequence

import numpy as np

from bruce.errors import UserError


class Parser(argparse.ArgumentParser):
    """ArgumentParser that reports bad arguments in one line (``bruce <cmd>: error: ...``) and exits with 2.

    Values starting with a negative number (``--theta -1.57,1.57,0,0,0``) are taken as values, not options
    (Python 3.13's rule; 3.11 only accepted plain numbers like ``-1.5``).
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = re.compile(r"^-\.?\d")

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see --help)\n")
        raise SystemExit(2)


def floats(text: str, n: int | None = None, name: str = "value") -> np.ndarray:
    """Parse ``"a,b,c"`` into finite floats; ``n`` fixes the count. Raises :class:`UserError` naming ``name``."""
    try:
        vals = [float(x) for x in text.split(",") if x.strip() != ""]
    except ValueError:
        raise UserError(f"{name}: expected comma-separated numbers, got {text!r}") from None
    if n is not None and len(vals) != n:
        raise UserError(f"{name}: expected {n} comma-separated numbers, got {len(vals)} in {text!r}")
    if not all(math.isfinite(v) for v in vals):
        raise UserError(f"{name}: values must be finite, got {text!r}")
    return np.array(vals)


def float_list(n: int | None = None, name: str = "value"):
    """An argparse ``type=`` for comma-separated floats (argparse then reports errors in one line, exit 2)."""

    def conv(text: str) -> np.ndarray:
        try:
            return floats(text, n, name)
        except UserError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    conv.__name__ = name
    return conv


def finite_float(text: str) -> float:
    """argparse ``type=`` for one finite float."""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite: {text!r}")
    return v


def gait_name_arg(text: str) -> str:
    """A gait name of :data:`bruce.control.gaits.GAIT_NAMES` (``bruce.`` prefix allowed), returned without the prefix."""
    from bruce.control.gaits import GAIT_NAMES

    name = text.strip().removeprefix("bruce.")
    if name not in GAIT_NAMES:
        raise argparse.ArgumentTypeError(f"unknown gait {text!r} (known: {', '.join(GAIT_NAMES)})")
    return name


def positive_float(text: str) -> float:
    """argparse ``type=`` for one finite float > 0."""
    v = finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {text!r}")
    return v


def to_jsonable(x: Any) -> Any:
    """Convert numpy scalars/arrays (nested in dicts/lists) to plain JSON types."""
    if isinstance(x, dict):
        return {str(k): to_jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [to_jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return to_jsonable(x.tolist())
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def print_json(obj: Any) -> None:
    """Print one JSON object on stdout."""
    print(json.dumps(to_jsonable(obj)))


def add_json_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one machine-readable JSON object on stdout")


def require(cond: bool, message: str) -> None:
    """Raise :class:`UserError` with ``message`` unless ``cond``."""
    if not cond:
        raise UserError(message)


def sequence_str(v: Sequence[float]) -> str:
    return ", ".join(f"{x:.6g}" for x in v)
