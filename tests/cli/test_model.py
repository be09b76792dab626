"""``bruce model params|fk|ik|actuator|check|stand``: JSON formats and one-line errors (exit 2)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from bruce.cli.main import main
from bruce.model import actuator as act
from bruce.model.kinematics import fk


def run(capsys, *args):
    """Run the CLI in-process; returns (exit code, parsed JSON or None, stderr)."""
    try:
        rc = main(list(args))
    except SystemExit as e:
        rc = e.code
    cap = capsys.readouterr()
    out = json.loads(cap.out) if cap.out.strip().startswith("{") else None
    return rc, out, cap.err


def test_params(capsys, robot):
    rc, out, _ = run(capsys, "model", "params", "--json")
    assert rc == 0
    k = robot.kin
    for key in ("hx", "hy", "hz", "d2", "a3", "a4", "a5", "a_toe", "a_heel"):
        assert out[key] == getattr(k, key)
    assert out["hy"] > 0 and out["mass_total"] == pytest.approx(robot.mass_total)
    # the robot's 16 actuators (10 BEAR legs, 6 Dynamixel arms) whatever the arms model
    assert (out["n_leg_joints"], out["n_arm_joints"], out["n_actuated"]) == (10, 6, 16)
    assert out["arms_model"] in ("lumped", "bodies")


def test_fk_format(capsys, robot):
    th = [-1.5708, 1.5708, 0.5, -1.0, 0.5]
    rc, out, _ = run(capsys, "model", "fk", "--leg", "left", "--theta", ",".join(map(str, th)), "--json")
    assert rc == 0
    assert set(out) == {"toe", "mid", "heel", "ankle", "R"}
    ref = fk(robot, "l", th)
    for key in ("toe", "mid", "heel", "ankle"):
        assert len(out[key]) == 3
        np.testing.assert_allclose(out[key], ref[key], atol=1e-15)
    np.testing.assert_allclose(np.array(out["R"]), ref["R"], atol=1e-15)


@pytest.mark.parametrize("point", ["mid", "toe", "heel", "ankle"])
def test_ik_round_trip_through_cli(capsys, robot, point):
    th = np.array(robot.joints.stand)
    ref = fk(robot, "r", th)
    p = ",".join(f"{x:.17g}" for x in ref[point])
    rc, out, _ = run(capsys, "model", "ik", "--leg", "right", "--p", p, "--x-dir", "1,0,0", "--point", point,
                     "--json")
    assert rc == 0 and set(out) == {"theta"}
    np.testing.assert_allclose(out["theta"], th, atol=1e-8)


def test_actuator_both_directions(capsys, robot):
    th = robot.joints.stand
    rc, out, _ = run(capsys, "model", "actuator", "--leg", "left", "--theta", ",".join(map(str, th)), "--json")
    assert rc == 0 and set(out) == {"phi", "velocity_map", "torque_map"}
    np.testing.assert_array_equal(out["velocity_map"], act.velocity_map("l"))
    np.testing.assert_array_equal(out["torque_map"], np.array(out["velocity_map"]).T)
    rc, back, _ = run(capsys, "model", "actuator", "--leg", "left", "--phi", ",".join(map(repr, out["phi"])), "--json")
    assert rc == 0 and set(back) == {"theta", "velocity_map", "torque_map"}
    np.testing.assert_allclose(back["theta"], th, atol=1e-15)


def test_check_passes(capsys):
    rc, out, _ = run(capsys, "model", "check", "--json", "--n", "5")
    assert rc == 0 and out["ok"] is True
    c = out["checks"]
    assert c["fk_pinocchio_m"]["value"] < 1e-9 and c["fk_mujoco_m"]["value"] < 1e-9
    assert c["H_rel"]["value"] < 1e-6 and c["Cv_G_rel"]["value"] < 1e-6 and c["mass_kg"]["ok"]
    assert all(v["ok"] for v in c.values())


def test_check_fails_on_a_bad_stand_pose(capsys, monkeypatch, robot, tmp_path):
    """A config whose stand pose is not balanced makes the check exit 1 (and say which check failed)."""
    for f in Path(robot.source).parent.glob("*.toml"):
        shutil.copy(f, tmp_path / f.name)
    text = (tmp_path / "robot.toml").read_text()
    text = re.sub(r"^stand = \[.*\]$", "stand = [-1.5707963267948966, 1.5707963267948966, 0.7, -1.1, 0.4]", text,
                  flags=re.M)
    (tmp_path / "robot.toml").write_text(text)
    monkeypatch.setenv("BRUCE_CONFIG_DIR", str(tmp_path))
    rc, out, _ = run(capsys, "model", "check", "--json", "--n", "2")
    assert rc == 1 and out["ok"] is False
    assert not out["checks"]["stand_com_offset_m"]["ok"] and out["checks"]["fk_pinocchio_m"]["ok"]


def test_stand(capsys, robot):
    rc, out, _ = run(capsys, "model", "stand", "--json")
    assert rc == 0
    np.testing.assert_allclose(out["theta"], robot.joints.stand, atol=1e-7)


@pytest.mark.parametrize("args, word", [
    (["ik", "--leg", "right", "--p", "0.03,-0.076,-0.6", "--x-dir", "1,0,0"], "unreachable"),
    (["ik", "--leg", "right", "--p", "0.03,-0.076,-0.4", "--x-dir", "0,0,0"], "invalid foot direction"),
    (["ik", "--leg", "left", "--p", "0.03,0.076,-0.42", "--x-dir", "-1,0,0"], "joint limits"),
    (["ik", "--leg", "right", "--p", "0.03,-0.076", "--x-dir", "1,0,0"], "expected 3"),
    (["fk", "--leg", "right", "--theta", "1,2,3,4"], "expected 5"),
    (["fk", "--leg", "middle", "--theta", "1,2,3,4,5"], "invalid choice"),
    (["fk", "--leg", "right", "--theta", "1,2,x,4,5"], "numbers"),
    (["fk", "--leg", "right", "--theta", "1,2,nan,4,5"], "finite"),
    (["actuator", "--leg", "right"], "required"),
    (["actuator", "--leg", "right", "--theta", "1,2,3,4,5", "--phi", "1,2,3,4,5"], "not allowed"),
    (["check", "--n", "0"], "> 0"),
])
def test_bad_input_exits_2_with_one_line(capsys, args, word):
    rc, out, err = run(capsys, "model", *args)
    assert rc == 2 and out is None
    lines = err.strip().splitlines()
    assert len(lines) == 1 and word in lines[0], err


def test_console_entry_point_negative_values(cli):
    r = cli("model", "fk", "--leg", "right", "--theta", "-1.5707963,1.5707963,0,0,0", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["R"][0][0] == pytest.approx(1.0)
