"""Campaign files: validation (bad files are one line, exit 2), per-run inputs as a pure function of file and index."""

from __future__ import annotations

import pytest

from bruce.campaign.results import wilson_interval
from bruce.campaign.spec import parse_campaign
from bruce.cli.main import main
from bruce.errors import UserError

GOOD = """
[campaign]
name = "t"
seed = 7
runs = 12
scenario = "walk"
duration = 1.0
[sample]
push_force = [10.0, 20.0]
push_angle = [0.0, 360.0]
push_time = [0.2, 0.4]
push_duration = [0.1]
vx = [0.3]
[grid]
yaw_rate = [0.0, 0.1, 0.2]
"""


def test_inputs_depend_on_file_and_index_only():
    c = parse_campaign(GOOD)
    a = [c.run_inputs(i) for i in range(12)]
    b = [c.run_inputs(i) for i in reversed(range(12))][::-1]
    assert a == b
    assert all(10.0 <= x["push_force"] <= 20.0 and 0.2 <= x["push_time"] <= 0.4 for x in a)
    assert [x["yaw_rate"] for x in a[:4]] == [0.0, 0.1, 0.2, 0.0]          # grid point i mod 3
    assert all(x["vx"] == 0.3 and x["push_duration"] == 0.1 for x in a)
    assert len({x["push_angle"] for x in a}) == 12
    # another seed, other draws; more runs keep the first runs' inputs and the digest (a campaign can be extended)
    assert parse_campaign(GOOD.replace("seed = 7", "seed = 8")).run_inputs(0) != a[0]
    longer = parse_campaign(GOOD.replace("runs = 12", "runs = 30"))
    assert longer.digest == c.digest and [longer.run_inputs(i) for i in range(12)] == a
    assert parse_campaign(GOOD.replace("[10.0, 20.0]", "[10.0, 21.0]")).digest != c.digest


def test_wilson_interval():
    lo, hi = wilson_interval(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    assert wilson_interval(0, 0) is None
    assert wilson_interval(10, 10)[1] == pytest.approx(1.0) and wilson_interval(0, 10)[0] == 0.0


BAD = {
    "not toml": "[campaign\nname=1",
    "no campaign": "[sample]\nvx = [0.1]\n",
    "unknown key": GOOD.replace("duration = 1.0", "durration = 1.0"),
    "unknown sampled": GOOD.replace("vx = [0.3]", "vz = [0.3]"),
    "lo > hi": GOOD.replace("[10.0, 20.0]", "[20.0, 10.0]"),
    "three values": GOOD.replace("[10.0, 20.0]", "[10.0, 15.0, 20.0]"),
    "not a number": GOOD.replace("[10.0, 20.0]", "[\"a\", 20.0]"),
    "no seed": GOOD.replace("seed = 7", ""),
    "runs 0": GOOD.replace("runs = 12", "runs = 0"),
    "unknown scenario": GOOD.replace("\"walk\"", "\"wlak\""),
    "unknown gait": GOOD.replace("scenario = \"walk\"", "scenario = \"walk\"\ngait = \"fly\""),
    "push without angle": GOOD.replace("push_angle = [0.0, 360.0]\n", ""),
    "fixed and sampled": GOOD.replace("duration = 1.0", "duration = 1.0\nvx = 0.2"),
    "velocity on stand": GOOD.replace("\"walk\"", "\"stand\""),
    "empty grid": GOOD.replace("[0.0, 0.1, 0.2]", "[]"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_file_one_line_exit_2(case, tmp_path, capsys):
    f = tmp_path / "c.toml"
    f.write_text(BAD[case])
    with pytest.raises(UserError):
        parse_campaign(BAD[case], str(f))
    rc = main(["campaign", "run", str(f), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.count("\n") == 1 and err.startswith("bruce campaign") and ": error: " in err and str(f) in err
    assert not (tmp_path / "out").exists()


def test_missing_file_and_bad_scheduler(tmp_path, capsys):
    assert main(["campaign", "run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    assert capsys.readouterr().err.count("\n") == 1
    f = tmp_path / "c.toml"
    f.write_text(GOOD)
    with pytest.raises(SystemExit) as e:
        main(["campaign", "run", str(f), "--out", str(tmp_path / "o"), "--scheduler", "localhost"])
    assert e.value.code == 2 and capsys.readouterr().err.count("\n") == 1
