"""Every registered subcommand has --help (exit 0); bad arguments give exit code 2 and one line on stderr."""

from __future__ import annotations

import argparse

import pytest

from bruce.cli.main import build_parser, main


def _walk(parser: argparse.ArgumentParser, path: tuple[str, ...] = ()):
    """Yield (path, parser, is_group) for every (sub)command parser in the tree."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    yield path, parser, bool(subs)
    for a in subs:
        for name, sp in a.choices.items():
            yield from _walk(sp, path + (name,))


COMMANDS = [(p, g) for p, _, g in _walk(build_parser()) if p]


def test_there_are_registered_commands():
    names = {p[0] for p, _ in COMMANDS}
    assert {"model", "bench"} <= names
    assert ("model", "check") in {p for p, _ in COMMANDS}


@pytest.mark.parametrize("path", [p for p, _ in COMMANDS], ids=lambda p: " ".join(p))
def test_help_exits_zero(path, capsys):
    with pytest.raises(SystemExit) as e:
        main([*path, "--help"])
    assert e.value.code == 0
    out = capsys.readouterr().out
    assert "usage: bruce" in out


@pytest.mark.parametrize("path, group", COMMANDS, ids=lambda p: " ".join(p) if isinstance(p, tuple) else "")
def test_bad_arguments_exit_2_with_one_line(path, group, capsys):
    bad = "no-such-subcommand" if group else "--no-such-option"
    with pytest.raises(SystemExit) as e:
        main([*path, bad])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert err and "\n" not in err, err
    assert "error" in err


def test_unknown_top_level_command_and_entry_point(cli):
    r = cli("no-such-command")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    r = cli("--help")
    assert r.returncode == 0 and "model" in r.stdout


@pytest.mark.parametrize("path", [("sim",), ("launch", "sim"), ("launch", "robot")], ids=" ".join)
def test_unknown_gait_is_one_line_before_anything_starts(path, capsys):
    with pytest.raises(SystemExit) as e:
        main([*path, "--gait", "skate", "--duration", "1"])
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert "\n" not in err and "unknown gait 'skate'" in err and "hop1" in err
