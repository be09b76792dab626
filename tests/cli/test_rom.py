"""``bruce rom push`` / ``bruce rom region``: JSON, plots, progress, bad input."""

from __future__ import annotations

import json

import pytest


def test_rom_push_json_and_plot(cli, tmp_path):
    png = tmp_path / "push.png"
    r = cli("rom", "push", "--force", "300", "--angle", "90", "--duration", "3.5", "--json", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["survived"] is True and d["steps"] >= 3 and d["qp_failures"] == 0
    assert d["max_dcm_offset"] > 0.2
    assert png.exists() and png.stat().st_size > 10000
    r = cli("rom", "push", "--force", "300", "--angle", "90", "--fixed-timing", "--duration", "3.5", "--json")
    assert json.loads(r.stdout)["survived"] is False


def test_rom_region_json_progress_and_plot(cli, tmp_path):
    png = tmp_path / "region.png"
    r = cli("rom", "region", "--angles", "2", "--fixed-timing", "--preview", "1", "--tol", "20", "--duration",
            "3.5", "--json", "--plot", str(png))
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert d["angles_deg"] == [0.0, 180.0]
    assert len(d["max_force_sim"]) == 2 and len(d["max_force_theory"]) == 2
    for s, t in zip(d["max_force_sim"], d["max_force_theory"]):
        assert abs(s - t) <= 25.0                     # bisection tolerance 20 N
    assert "2/2" in r.stderr                          # progress line
    assert png.exists()


@pytest.mark.parametrize("args", [
    ["rom", "push", "--force", "-5"],
    ["rom", "push", "--force", "10", "--preview", "0"],
    ["rom", "push", "--force", "10", "--set", "com_height=0"],
    ["rom", "push", "--force", "10", "--set", "T_s_min=0.6"],
    ["rom", "region", "--angles", "0"],
    ["rom", "push", "--force", "10", "--dt", "0"],
])
def test_rom_bad_input_exits_2(cli, args):
    r = cli(*args)
    assert r.returncode == 2
    assert len([ln for ln in r.stderr.splitlines() if ln.strip()]) == 1, r.stderr
