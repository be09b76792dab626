"""``bruce plan`` commands: JSON output and one-line errors (exit 2) on bad input."""

from __future__ import annotations

import json
import math
import re

import pytest

from bruce.control.dcm.nominal import nominal_gait

TABLE32 = ["--com-height", "0.8", "--ts-min", "0.2", "--lx-min", "-0.5", "--lx-max", "0.5",
           "--ly-left", "-0.4,-0.05", "--ly-right", "0.05,0.4"]


def test_plan_nominal_and_viability_json(cli):
    r = cli("plan", "nominal", "--com-height", "0.8", "--ts", "0.35", "--tf", "0.15", "--vx", "0.3", "--vy", "0",
            "--dy", "0.2", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    g = nominal_gait(math.sqrt(9.81 / 0.8), 0.35, 0.15, 0.3, 0.0, 0.2)
    assert d["omega"] == pytest.approx(g.omega)
    assert d["L"]["left"] == pytest.approx(list(g.L["l"]))
    assert d["b"]["right"] == pytest.approx(list(g.b["r"]))
    assert d["cdot"]["left"] == pytest.approx(list(g.cd["l"]))
    r = cli("plan", "viability", *TABLE32, "--json")
    assert r.returncode == 0, r.stderr
    inf = json.loads(r.stdout)
    eta = math.exp(math.sqrt(9.81 / 0.8) * 0.2)
    assert inf["x_max"] == pytest.approx(0.5 / (eta - 1))
    assert inf["y_min_left"] == pytest.approx((eta * -0.4 + 0.05) / (eta**2 - 1))   # corrected (3.92)
    r = cli("plan", "viability", *TABLE32, "--steps", "2", "--json")
    two = json.loads(r.stdout)
    assert abs(two["x_max"]) < abs(inf["x_max"])
    r = cli("plan", "step", "--gait", "rom", "--vx", "0.3", "--tau", "0.1", "--dcm", "0.3,0.05", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    assert s["status"] == "solved" and max(s["residuals"].values()) < 1e-5


@pytest.mark.parametrize("args", [
    ["plan", "nominal", "--com-height", "0"],
    ["plan", "nominal", "--ts", "-0.1"],
    ["plan", "nominal", "--tf", "-0.1"],
    ["plan", "viability", "--com-height", "-1"],
    ["plan", "viability", "--ts-min", "0"],
    ["plan", "viability", "--lx-min", "0.5", "--lx-max", "-0.5"],
    ["plan", "viability", "--ly-left", "-0.05,-0.4"],
    ["plan", "viability", "--steps", "0"],
    ["plan", "step", "--gait", "no_such_gait"],
    ["plan", "step", "--set", "T_s=-1"],
])
def test_bad_input_exits_2_with_one_line(cli, args):
    r = cli(*args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1, r.stderr
    assert "error" in lines[0]
    assert r.stdout == ""


@pytest.mark.parametrize("argv", [("plan", "nominal", "--vx", "0.3"), ("plan", "step"),
                                  ("rom", "push", "--force", "10", "--duration", "3")])
def test_human_output_has_units_and_no_python_reprs(cli, argv):
    r = cli(*argv)
    assert r.returncode == 0, r.stderr
    assert not re.search(r"\b(True|False|None)\b|\d\.\d{7,}|\{'|\[\[", r.stdout), r.stdout
    assert " m" in r.stdout and " s" in r.stdout
