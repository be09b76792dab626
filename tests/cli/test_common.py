"""bruce.cli.common: the parser that makes every bad argument one line and exit 2, and the argparse types.

(Help text free of markup, descriptions, the README's commands and the misspelled-flag suggestion through
``bruce sim`` are asserted by tests/cli/test_help.py.)"""

from __future__ import annotations

import argparse
import os

import numpy as np
import pytest

from bruce.cli import common as C
from bruce.errors import UserError
from bruce.sim.scenario import duration_max


def _argerr(conv, text):
    with pytest.raises(argparse.ArgumentTypeError) as e:
        conv(text)
    assert "\n" not in str(e.value)
    return str(e.value)


def test_parser_errors_are_one_line_exit_2(capsys):
    p = C.Parser(prog="bruce demo")
    p.add_argument("--vx", type=C.finite_float)
    with pytest.raises(SystemExit) as e:
        p.parse_args(["--vx", "nan"])
    err = capsys.readouterr().err
    assert e.value.code == 2 and err.count("\n") == 1
    assert err.startswith("bruce demo: error: argument --vx: must be finite: 'nan'") and err.endswith("(see --help)\n")


def test_negative_number_lists_are_values_not_options():
    p = C.Parser(prog="bruce demo")
    p.add_argument("--theta", type=C.float_list(5, "--theta"))
    p.add_argument("-x", action="store_true")
    a = p.parse_args(["--theta", "-1.57,1.57,0,0,-.5"])
    np.testing.assert_array_equal(a.theta, [-1.57, 1.57, 0, 0, -0.5])


def test_unknown_arguments_suggest_the_closest_option(capsys):
    p = C.Parser(prog="bruce demo")
    p.add_argument("--duration")
    with pytest.raises(SystemExit):
        p.unknown_arguments(["--duraton=3"])
    assert "unrecognized arguments: --duraton=3; did you mean --duration?" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        p.unknown_arguments(["zzz"])
    assert "did you mean" not in capsys.readouterr().err


def test_subcommands_added_with_help_only_get_it_as_their_description():
    p = C.Parser(prog="bruce")
    sub = p.add_subparsers()
    s = sub.add_parser("scan", help="list the devices on a bus")
    assert s.description == "List the devices on a bus."
    assert sub.add_parser("x", help="h", description="own").description == "own"


def test_help_formatter_keeps_list_lines_and_plain_text():
    p = C.Parser(prog="bruce demo", description="Runs ``bruce sim`` (:mod:`bruce.sim`).\n\nModes:\n- stand  stands\n"
                                                 "- walk  walks")
    text = p.format_help()
    assert "Runs 'bruce sim' (bruce.sim)." in text
    assert "Modes:\n- stand  stands\n- walk  walks" in text


def test_floats_name_the_argument():
    np.testing.assert_array_equal(C.floats("1, 2,3,"), [1.0, 2.0, 3.0])
    for text, n, words in (("1,a", None, "expected comma-separated numbers"), ("1,2", 3, "expected 3"),
                           ("1,inf", None, "values must be finite")):
        with pytest.raises(UserError) as e:
            C.floats(text, n, "--kp")
        assert str(e.value).startswith("--kp: ") and words in str(e.value)
    assert "--kp: expected 2" in _argerr(C.float_list(2, "--kp"), "1")
    assert C.float_list(2, "--kp").__name__ == "--kp"   # argparse names the type in its message


def test_number_types():
    assert C.finite_float("-1.5") == -1.5
    assert _argerr(C.finite_float, "x") == "not a number: 'x'"
    assert C.positive_int("3") == 3
    assert "expected an integer" in _argerr(C.positive_int, "1.5")
    assert "must be >= 1" in _argerr(C.positive_int, "0")
    assert "must be > 0" in _argerr(C.positive_float, "0")
    assert "must be finite" in _argerr(C.positive_float, "1e309")
    assert C.run_duration("2.5") == 2.5
    assert "config/sim.toml [run]" in _argerr(C.run_duration, repr(duration_max() * 10))


def test_gait_names():
    assert C.gait_name_arg("bruce.run") == "run" and C.gait_name_arg(" hop1 ") == "hop1"
    msg = _argerr(C.gait_name_arg, "moonwalk")
    assert msg.startswith("unknown gait 'moonwalk' (known: walk, run")


def test_output_file_is_checked_before_anything_runs(tmp_path):
    ok = str(tmp_path / "plot.png")
    assert C.output_file(ok) == ok
    assert "does not exist" in _argerr(C.output_file, str(tmp_path / "nope" / "x.png"))
    assert "is a folder" in _argerr(C.output_file, str(tmp_path))
    assert "is a folder" in _argerr(C.output_file, str(tmp_path) + os.sep)
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if not os.access(ro, os.W_OK):   # root writes anywhere: the check has nothing to refuse then
            assert "is not writable" in _argerr(C.output_file, str(ro / "x.png"))
    finally:
        ro.chmod(0o700)


def test_require_and_sequence_str():
    C.require(True, "never")
    with pytest.raises(UserError, match="^bad thing$"):
        C.require(False, "bad thing")
    assert C.sequence_str([1.0, 0.1234567, -2e-7]) == "1, 0.123457, -2e-07"
