"""bruce.model.mjcf: the generated MuJoCo model's conventions (actuator order, contact geoms at the sole, options).

(Masses, points and the mass matrix against pinocchio: tests/model/test_check.py and test_dynamics.py; the arm
bodies: tests/model/test_arms.py.)"""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bruce import GRAVITY
from bruce.enums import CONTACTS
from bruce.model.mjcf import TIMESTEP, build_mjcf, build_mujoco_model
from bruce.model.structure import all_joints


@pytest.fixture(scope="module")
def mj(robot):
    return build_mujoco_model(robot)


def test_options_and_the_ten_leg_motors_first_in_package_order(robot, mj):
    assert mj.opt.timestep == TIMESTEP
    np.testing.assert_array_equal(mj.opt.gravity, [0, 0, -GRAVITY])
    assert mj.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    names = [j.name for j in all_joints(robot)]
    assert [mj.actuator(k).name for k in range(mj.nu)] == names
    for k, n in enumerate(names):
        assert mj.actuator_trnid[k, 0] == mj.joint(n).id
    m2 = mujoco.MjModel.from_xml_string(build_mjcf(robot, timestep=0.001, floor=False,
                                                   extra_actuator='<motor name="x" joint="knee_r"/>'))
    assert m2.opt.timestep == 0.001 and m2.nu == 11 and m2.actuator(10).name == "x"   # extras after the legs
    assert "floor" not in [m2.geom(i).name for i in range(m2.ngeom)]
    assert mj.geom("floor").id >= 0


def test_free_joint_first_and_joint_armature(robot, mj):
    assert (mj.nq, mj.nv) == (17, 16)   # free joint qpos (p, quat wxyz) then the ten DH angles
    assert mj.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    for j in all_joints(robot):
        dof = mj.jnt_dofadr[mj.joint(j.name).id]
        assert mj.dof_armature[dof] == pytest.approx(robot.actuators.joint_armature[j.index])


def test_only_the_toe_and_heel_capsules_touch_the_floor(mj):
    colliding = {mj.geom(i).name for i in range(mj.ngeom) if mj.geom_contype[i] != 0}
    assert colliding == set(CONTACTS) | {"torso"}   # limbs and soles are visual only
    assert mj.geom_conaffinity[mj.geom("torso").id] == 0      # robot parts never collide with each other


def test_contact_capsules_lowest_line_is_at_the_sole_point(robot, mj):
    """Base upright, stand pose (feet flat): each capsule's lowest point is at the height of its foot site."""
    d = mujoco.MjData(mj)
    d.qpos[:] = 0.0
    d.qpos[2], d.qpos[3] = 0.5, 1.0
    d.qpos[7:12] = d.qpos[12:17] = robot.joints.stand
    mujoco.mj_kinematics(mj, d)
    for name in CONTACTS:
        g = mj.geom(name).id
        axis = d.geom_xmat[g].reshape(3, 3)[:, 2]
        assert abs(axis[2]) < 1e-6                                  # lying along the foot's lateral axis
        lowest = d.geom_xpos[g][2] - mj.geom_size[g][0]
        assert lowest == pytest.approx(d.site(name).xpos[2], abs=1e-6)
        assert d.geom_xpos[g][0] == pytest.approx(d.site(name).xpos[0], abs=1e-6)


def test_default_text_is_unchanged_by_empty_extras(robot):
    assert build_mjcf(robot) == build_mjcf(robot, extra_world="", extra_actuator="", extra_asset="",
                                           extra_world_end="")
    assert "<asset>" not in build_mjcf(robot)
