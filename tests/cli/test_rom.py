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



def _main(argv: list[str]) -> int:
    from bruce.cli.main import main

    try:
        return main(argv)
    except SystemExit as e:       # argparse's errors
        return int(e.code or 0)


def test_rom_fig35_writes_the_figure_and_its_json(capsys, tmp_path):
    png = tmp_path / "fig35.png"
    assert _main(["rom", "fig35", "--out", str(png), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["viable"] is True and d["gait"] == "rom" and d["plot"] == str(png)
    lo, hi = d["viability_kernel"]["lo"], d["viability_kernel"]["hi"]
    assert all(a <= x <= b for a, x, b in zip(lo, d["xi_T"], hi))
    assert png.exists() and png.stat().st_size > 10000


@pytest.mark.parametrize("args", [
    ["fig34", "--ts", "0,0.3"],
    ["fig28", "--td", "0"],
    ["fig28", "--steps", "500"],
    ["fig33", "--vx", "a"],
    ["fig37", "--previews", "0"],
    ["fig35", "--out", "/nonexistent/x.png"],
])
def test_rom_figure_bad_input_exits_2(capsys, args, tmp_path):
    out = tmp_path / "x.png"
    assert _main(["rom", *args] + ([] if "--out" in args else ["--out", str(out)])) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert not out.exists()
