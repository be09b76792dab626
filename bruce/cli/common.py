"""Helpers shared by the CLI subcommands: the one-line-error parser, number-list parsing and JSON output."""

from __future__ import annotations

import argparse
import difflib
import math
import re
import sys
from typing import Any, Sequence

import numpy as np

from bruce.errors import UserError
from bruce.jsonout import print_json, to_jsonable  # noqa: F401 (the CLI's JSON output)


_ROLE = re.compile(r":(?:mod|func|class|meth|attr|data|exc|obj|ref):`~?([^`]+)`")
_LITERAL = re.compile(r"``([^`]+)``")
_LIST_ITEM = re.compile(r"^\s*(?:[-*]\s|\d+[.)]\s|\S+ {2,}\S)")


def plain_text(text: str) -> str:
    """Docstring markup as a terminal shows it: Sphinx roles become their target, double-backquoted literals become
    single-quoted. Help texts come from docstrings written for the API docs; ``--help`` is read as plain text."""
    return _LITERAL.sub(r"'\1'", _ROLE.sub(r"\1", text))


class HelpFormatter(argparse.HelpFormatter):
    """argparse's formatter with plain text (:func:`plain_text`) and the line structure of descriptions kept:
    paragraphs are refilled, but a paragraph of list lines (``- item``, ``1. item``, ``key  meaning``) keeps one
    line per item instead of being squashed into one."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        out = []
        for para in re.split(r"\n\s*\n", plain_text(text).strip("\n")):
            lines = para.splitlines()
            if len(lines) > 1 and all(_LIST_ITEM.match(ln) or ln.startswith("  ") for ln in lines[1:]):
                out.append("\n".join(indent + ln.rstrip() for ln in lines))
            else:
                out.append(super()._fill_text(para, width, indent))
        return "\n\n".join(out)

    def _split_lines(self, text: str, width: int) -> list[str]:
        return super()._split_lines(plain_text(text), width)


class _SubParsers(argparse._SubParsersAction):
    """Subcommands whose ``--help`` describes them: a subparser added with ``help=`` only (the one-line summary of
    the parent's list) gets that line as its description too."""

    def add_parser(self, name: str, **kwargs: Any) -> argparse.ArgumentParser:
        if kwargs.get("help") and not kwargs.get("description"):
            kwargs["description"] = kwargs["help"][0].upper() + kwargs["help"][1:] + "."
        return super().add_parser(name, **kwargs)


class Parser(argparse.ArgumentParser):
    """ArgumentParser that reports bad arguments in one line (``bruce <cmd>: error: ...``) and exits with 2.

    Values starting with a negative number (``--theta -1.57,1.57,0,0,0``) are taken as values, not options
    (Python 3.13's rule; 3.11 only accepted plain numbers like ``-1.5``). Help is plain text
    (:class:`HelpFormatter`).
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)
        self.register("action", "parsers", _SubParsers)
        self._negative_number_matcher = re.compile(r"^-\.?\d")

    def unknown_arguments(self, extras: list[str]) -> None:
        """Report arguments this (sub)command does not take, with the closest option as a suggestion; exits 2."""
        opts = [o for a in self._actions for o in a.option_strings]
        flag = next((x for x in extras if x.startswith("-")), extras[0])
        close = difflib.get_close_matches(flag.split("=", 1)[0], opts, n=1)
        hint = f"; did you mean {close[0]}?" if close else ""
        self.error(f"unrecognized arguments: {' '.join(extras)}{hint}")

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


def output_file(text: str) -> str:
    """argparse ``type=`` for a file a command will write: its folder must exist and be writable, checked when the
    arguments are parsed (a plot path with a typo must not cost a whole simulation before it fails)."""
    import os

    d = os.path.dirname(os.path.abspath(text)) or "."
    if not text or text.endswith(os.sep) or os.path.isdir(text):
        raise argparse.ArgumentTypeError(f"{text!r} is a folder, expected a file name")
    if not os.path.isdir(d):
        raise argparse.ArgumentTypeError(f"{text}: folder {d} does not exist")
    if not os.access(d, os.W_OK):
        raise argparse.ArgumentTypeError(f"{text}: folder {d} is not writable")
    return text


def run_duration(text: str) -> float:
    """argparse ``type=`` for a simulated duration [s]: > 0 and at most ``[run] duration_max`` of config/sim.toml."""
    from bruce.sim.scenario import duration_max

    v = positive_float(text)
    if v > duration_max():
        raise argparse.ArgumentTypeError(f"must be at most {duration_max():g} s (config/sim.toml [run]): {text!r}")
    return v


def positive_int(text: str) -> int:
    """argparse ``type=`` for one integer >= 1."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {text!r}")
    return v


def positive_float(text: str) -> float:
    """argparse ``type=`` for one finite float > 0."""
    v = finite_float(text)
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {text!r}")
    return v


def add_json_flag(p: argparse.ArgumentParser) -> None:
    p.add_argument("--json", action="store_true", help="print one machine-readable JSON object on stdout")


def require(cond: bool, message: str) -> None:
    """Raise :class:`UserError` with ``message`` unless ``cond``."""
    if not cond:
        raise UserError(message)


def sequence_str(v: Sequence[float]) -> str:
    return ", ".join(f"{x:.6g}" for x in v)
