"""Every ``bruce ... --help`` reads as plain text, and every command the README lists exists."""

from __future__ import annotations

import argparse
import pathlib
import re

import pytest

from bruce.cli.common import plain_text
from bruce.cli.main import build_parser, main

README = pathlib.Path(__file__).resolve().parents[2] / "README.md"
MARKUP = re.compile(r"``|:(?:mod|func|class|meth|attr|data|exc|obj|ref):`")


def _walk(p: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    yield path, p
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for name, sp in a.choices.items():
                yield from _walk(sp, path + (name,))


COMMANDS = dict(_walk(build_parser()))


@pytest.mark.parametrize("path", sorted(COMMANDS), ids=lambda p: " ".join(p) or "bruce")
def test_help_is_plain_text(path):
    text = COMMANDS[path].format_help()
    assert not MARKUP.search(text), f"bruce {' '.join(path)} --help shows markup: {MARKUP.findall(text)}"


def test_every_subcommand_has_a_description():
    missing = [" ".join(p) for p, parser in COMMANDS.items() if p and not (parser.description or "").strip()]
    assert missing == []


def test_plain_text_rewrites_roles_and_literals():
    assert plain_text("see :mod:`bruce.shm` and ``--json``; :func:`~a.b`") == "see bruce.shm and '--json'; a.b"


def test_every_command_in_the_readme_exists():
    rows = [ln for ln in README.read_text().splitlines() if ln.startswith("| `bruce ")]
    assert rows
    for row in rows:
        for cell in re.findall(r"`(bruce [^`]*)`", row.split("|")[1]):
            words = cell.split()[1:]
            head = words[0]
            assert (head,) in COMMANDS, f"README lists {cell!r}: no command {head!r}"
            if len(words) > 1 and not words[1].startswith(("-", "[")):
                for sub in words[1].split("\\|"):
                    if (head, sub) in COMMANDS or not any(len(p) == 2 and p[0] == head for p in COMMANDS):
                        continue
                    pytest.fail(f"README lists {cell!r}: no subcommand 'bruce {head} {sub}'")


def test_a_misspelled_flag_is_reported_by_its_command_with_a_suggestion(capsys):
    with pytest.raises(SystemExit) as e:
        main(["sim", "--vxx", "0.2"])
    err = capsys.readouterr().err.strip()
    assert e.value.code == 2 and len(err.splitlines()) == 1
    assert err.startswith("bruce sim: error: unrecognized arguments: --vxx") and "did you mean --vx?" in err
