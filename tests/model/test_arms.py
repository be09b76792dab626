"""The arms in the models (issue 25): config parsing, the torso correction, the 16-joint models, the lumped switch."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from bruce.errors import ConfigError
from bruce.model.arms import arm_links_in_base, composite, load_arms, torso_inertia
from bruce.model.check import TOLERANCES, arm_errors
from bruce.model.mjcf import build_mjcf, build_mujoco_model
from bruce.model.pin_model import NQ, NQ_FULL, NV, NV_FULL, build_full_model, build_model, neutral_q


def _with_arms(robot, **changes):
    return dataclasses.replace(robot, arms={**robot.arms, **changes})


def test_the_arms_are_six_joints_with_the_robot_datas_masses_and_limits(robot):
    arms = load_arms(robot)
    assert [j.name for j in arms.joints] == ["shoulder_pitch_r", "shoulder_roll_r", "elbow_r",
                                             "shoulder_pitch_l", "shoulder_roll_l", "elbow_l"]
    # robot data 8a: 2 x 0.0493169 + 0.024 + 0.0313652 + 2 x 0.0524404
    assert arms.mass == pytest.approx(0.2588798, abs=1e-12)
    # robot data 3: shoulder roll [-1.9, pi/2] mirrored for the right arm, elbow +-2.3
    assert arms.lower[[1, 4]].tolist() == pytest.approx([-np.pi / 2, -1.9])
    assert arms.upper[[1, 4]].tolist() == pytest.approx([1.9, np.pi / 2])
    assert np.all(arms.lower <= arms.hold) and np.all(arms.hold <= arms.upper)


def test_the_torso_plus_the_arms_is_the_lumped_body_mass_com_and_inertia(robot):
    arms = load_arms(robot)
    torso = torso_inertia(robot, arms)
    assert torso.mass == pytest.approx(robot.body.mass - arms.mass, abs=1e-12)
    assert np.linalg.eigvalsh(torso.inertia).min() > 0
    whole = composite([torso, *arm_links_in_base(arms, arms.lumped_at)])
    assert whole.mass == pytest.approx(robot.body.mass, abs=1e-12)
    assert np.abs(whole.com - robot.body.com).max() < 1e-15
    assert np.abs(whole.inertia - robot.body.inertia).max() < 1e-15


def test_the_16_joint_model_keeps_the_real_robots_total_mass_and_com(robot):
    full = build_full_model(robot)
    assert (full.nq, full.nv) == (NQ_FULL, NV_FULL) == (23, 22)
    assert pin.computeTotalMass(full) == pytest.approx(robot.mass_total, abs=1e-12)
    assert robot.mass_total == pytest.approx(4.530, abs=5e-4)   # robot data 8b: the controller model's total
    lumped = build_model(robot)
    arms = load_arms(robot)
    q = neutral_q(robot, 0.4)
    com_full = pin.centerOfMass(full, full.createData(), np.r_[q, arms.lumped_at])
    com_lumped = pin.centerOfMass(lumped, lumped.createData(), q)
    assert np.abs(com_full - com_lumped).max() < 1e-15
    # another arm posture moves the CoM (the arms are bodies): raising both arms forward lifts it
    raised = arms.lumped_at.copy()
    raised[[0, 3]] = [1.2, 1.2]
    assert not np.allclose(pin.centerOfMass(full, full.createData(), np.r_[q, raised]), com_lumped, atol=1e-3)


def test_bodies_gives_the_controllers_the_arms_locked_at_hold_equal_to_the_lumped_model(robot):
    lumped = build_model(robot)
    locked = build_model(_with_arms(robot, model="bodies"))
    assert (locked.nq, locked.nv) == (NQ, NV)
    assert [locked.frames[i].name for i in range(lumped.nframes)] == [f.name for f in lumped.frames]
    assert np.array_equal(locked.armature, lumped.armature)
    rng = np.random.default_rng(1)
    dl, dk = lumped.createData(), locked.createData()
    for _ in range(5):
        q = pin.randomConfiguration(lumped, -np.ones(NQ), np.ones(NQ))
        v = rng.normal(size=NV)
        assert np.abs(pin.crba(lumped, dl, q) - pin.crba(locked, dk, q)).max() < 1e-12
        assert np.abs(pin.nle(lumped, dl, q, v) - pin.nle(locked, dk, q, v)).max() < 1e-12


def test_lumped_is_the_default_and_leaves_the_mujoco_model_without_arms(robot):
    assert load_arms(robot).model == "lumped"
    m = build_mujoco_model(robot)
    assert (m.nq, m.nv, m.nu) == (17, 16, 10)
    assert "shoulder_pitch_r" not in build_mjcf(robot)
    mb = build_mujoco_model(_with_arms(robot, model="bodies"))
    assert (mb.nq, mb.nv, mb.nu) == (23, 22, 16)
    assert [mb.actuator(i).name for i in range(10)] == [mb.joint(i + 1).name for i in range(10)]   # ctrl[:10]: legs
    assert mb.body_mass.sum() == pytest.approx(robot.mass_total, abs=1e-12)
    # an extra actuator (the seesaw terrain's) stays at ctrl[10]: the arm motors come after it
    xml = build_mjcf(_with_arms(robot, model="bodies"), extra_actuator='<motor name="extra" joint="knee_r"/>')
    assert xml.index('name="extra"') < xml.index('<motor name="shoulder_pitch_r"')


def test_model_check_covers_the_arms(robot):
    err = arm_errors(robot, 10, np.random.default_rng(0))
    assert set(err) == {k for k in TOLERANCES if k.startswith("arms_")}
    for k, v in err.items():
        assert v <= TOLERANCES[k], (k, v)


@pytest.mark.parametrize("change,match", [
    ({"model": "floppy"}, "arms.model"),
    ({"hold": [0.0, 3.0, 0.5, 0.0, -1.5, -0.5]}, "arms.hold: outside the joint limits"),
    ({"elbow_xyz": [0.1, "x", 0.0]}, "arms.elbow_xyz"),
    ({"names": ["elbow", "shoulder_roll", "shoulder_pitch"]}, "arms.names"),
    ({"colour": "red"}, "unknown key 'colour'"),
])
def test_a_bad_arms_table_is_one_config_error(robot, change, match):
    with pytest.raises(ConfigError, match=match):
        load_arms(_with_arms(robot, **change))


def test_moving_the_locked_arms_in_place_equals_locking_them_there(robot):
    from bruce.model.pin_model import locked_arms_model, set_arm_posture

    bodies = _with_arms(robot, model="bodies")
    q_arms = np.array([0.8, 1.2, 1.0, -0.3, -1.0, -1.4])
    moved = build_model(bodies)
    set_arm_posture(moved, bodies, q_arms)
    there = locked_arms_model(bodies, q_arms)
    q = neutral_q(robot, 0.4)
    v = np.random.default_rng(3).normal(size=NV)
    dm, dt = moved.createData(), there.createData()
    assert np.abs(pin.crba(moved, dm, q) - pin.crba(there, dt, q)).max() < 1e-12
    assert np.abs(pin.nle(moved, dm, q, v) - pin.nle(there, dt, q, v)).max() < 1e-12
    held = build_model(bodies)
    assert np.abs(pin.centerOfMass(moved, dm, q) - pin.centerOfMass(held, held.createData(), q)).max() > 1e-3
