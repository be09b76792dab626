"""The reduced-order walker as a campaign model (``[campaign] model = "rom"``, issue 23): the same samples as the full
robot's file, rows with the full robot's keys, the walker's fall rule; and the planner's ``preview`` (``bruce sim
--preview``, a campaign's ``preview``). Runs are 1.8 s on the walker (under a second each), no Dask cluster: the
worker's task function is called here (the engine's own tests run it on clusters)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from bruce.campaign.results import summarize_rows
from bruce.campaign.spec import load_campaign, parse_campaign
from bruce.cli.main import main
from bruce.errors import UserError

ROOT = Path(__file__).resolve().parents[2]

ROM = """
[campaign]
name = "rom-test"
seed = 7
runs = 2
scenario = "walk"
duration = 1.8
gait = "walk"
model = "rom"
{extra}
[sample]
push_force = [15.0, 15.0]
push_angle = [0.0, 360.0]
push_time = [1.0, 1.3]
push_duration = [0.1, 0.1]
vx = [0.3]
"""


def test_rom_campaign_has_the_full_files_samples_and_digest():
    """docs/campaigns-push15-rom.toml draws the same 200 pushes as docs/campaigns-push15.toml; the full file's
    digest is the one of its committed results (the model key changed no old digest)."""
    full = load_campaign(ROOT / "docs/campaigns-push15.toml")
    rom = load_campaign(ROOT / "docs/campaigns-push15-rom.toml")
    assert (full.model, rom.model) == ("full", "rom") and full.runs == rom.runs == 200
    assert all(full.run_inputs(i) == rom.run_inputs(i) for i in range(full.runs))
    assert full.digest == json.loads((ROOT / "docs/campaign-push15-summary.json").read_text())["digest"]
    assert rom.digest != full.digest


def test_rom_runs_are_rows_with_the_full_robots_keys():
    from bruce.campaign.engine import _task

    camp = parse_campaign(ROM.format(extra=""))
    rows = [_task(i, camp.run_seed(i), camp.fixed, camp.run_inputs(i), camp.model) for i in range(camp.runs)]
    for i, r in enumerate(rows):
        assert r["status"] == "ok", r.get("traceback")
        assert r["sim.model"] == "rom" and r["sim.gait"] == "bruce.walk" and r["sim.preview"] == 3
        assert r["survived"] is (not r["sim.fell"])
        assert r["sim.pushes.0.t"] == camp.run_inputs(i)["push_time"] and r["sim.pushes.0.force"] == 15.0
        assert 0.0 <= r["phase.0.fraction"] <= 1.0 and r["phase.0.stance"] in (0, 1)
        assert r["sim.qp_failures"] == 0 and abs(r["sim.mean_velocity.0"] - 0.3) < 0.15
        json.dumps(r)                         # a row is plain JSON (rows.jsonl)
    s = summarize_rows(camp, rows)
    assert s["completed"] == 2 and s["survived"] == sum(r["survived"] for r in rows)
    # the preview steps reach the walker's planner
    p1 = parse_campaign(ROM.format(extra="preview = 1"))
    assert _task(0, p1.run_seed(0), p1.fixed, p1.run_inputs(0), p1.model)["sim.preview"] == 1


@pytest.mark.parametrize("extra, what", [
    ('model = "mujoco"', "model"),
    ("yaw_rate = 0.2", "does not turn"),
    ('terrain = "slats"', "flat ground"),
    ('push = ["1.0:10:90:0.1"]', "at most one push"),
    ("preview = 0", "preview"),
])
def test_rom_campaign_bad_files(extra, what):
    text = ROM.format(extra=extra)
    if extra.startswith("model"):
        text = text.replace('model = "rom"\n', "")
    with pytest.raises(UserError, match=what):
        parse_campaign(text)


def test_push_body_grid_makes_leg_pushes_and_the_walker_refuses_them():
    from bruce.campaign.run import build_run_scenario

    text = ROM.format(extra="").replace('model = "rom"\n', "") + '[grid]\npush_body = ["torso", "shank_l"]\n'
    camp = parse_campaign(text)
    bodies = [build_run_scenario(camp.fixed, camp.run_inputs(i)).pushes[0].body for i in range(2)]
    assert bodies == ["torso", "shank_l"]
    with pytest.raises(UserError, match="torso only"):
        parse_campaign(ROM.format(extra="") + '[grid]\npush_body = ["torso", "shank_l"]\n')
    with pytest.raises(UserError, match="elbow"):
        parse_campaign(text.replace('"shank_l"', '"elbow"'))


def test_random_push_sequences_are_seeded_per_run():
    from bruce.campaign.run import build_run_scenario

    text = """
[campaign]
name = "seq"
seed = 3
runs = 2
scenario = "walk"
duration = 6.0
random_pushes = "3:10-15:0.05-0.15"
[sample]
push_seed = [0, 1000000]
"""
    camp = parse_campaign(text)
    runs = [build_run_scenario(camp.fixed, camp.run_inputs(i)).pushes for i in range(2)]
    assert all(len(p) == 3 for p in runs) and runs[0] != runs[1]
    assert build_run_scenario(camp.fixed, camp.run_inputs(0)).pushes == runs[0]
    with pytest.raises(UserError, match="random_pushes"):
        parse_campaign(text.replace('random_pushes = "3:10-15:0.05-0.15"\n', ""))
    with pytest.raises(UserError, match="random"):
        parse_campaign(text.replace("3:10-15", "3:10-1e9"))


def test_preview_reaches_every_gaits_planner():
    """``bruce sim --preview N``: the hook the inline runner applies to the walking controller."""
    from bruce.campaign.run import preview_hook
    from bruce.config import load_robot
    from bruce.threads.high_level import HighLevelComponent

    comp = HighLevelComponent(load_robot(), "walk")
    assert comp.walk.planner.N == 3 and preview_hook(None) is None
    assert preview_hook(1)(comp) is comp
    assert comp.walk.planner.N == 1 and all(g.planner.N == 1 and g.params.preview == 1
                                            for g in comp.walk._gaits.values())


@pytest.mark.parametrize("argv", [["sim", "--preview", "0"], ["sim", "--preview", "x"],
                                  ["sim", "--preview", "2", "--runner", "lockstep"]])
def test_sim_preview_bad_input_is_one_line_exit_2(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as e:
        rc = e.code
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "preview" in err, err
