"""The pinocchio and MuJoCo models generated from config/robot.toml agree with each other and with the config."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin

from bruce.model.mjcf import build_mujoco_model
from bruce.model.pin_model import build_model


def _random_states(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        th = rng.uniform(robot.joints.lower, robot.joints.upper, size=(2, 5)).ravel()
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        yield rng.normal(size=3), quat, th   # quat (w, x, y, z)


def test_total_mass_matches_config(robot):
    m = build_model(robot)
    mj = build_mujoco_model(robot)
    assert abs(pin.computeTotalMass(m) - robot.mass_total) < 1e-12
    assert abs(mj.body_mass.sum() - robot.mass_total) < 1e-12


def test_pinocchio_and_mujoco_agree_on_points_and_mass_matrix(robot):
    pm = build_model(robot)
    pd = pm.createData()
    mm = build_mujoco_model(robot)
    md = mujoco.MjData(mm)
    for p, quat, th in _random_states(robot, 50):
        md.qpos[:3], md.qpos[3:7], md.qpos[7:] = p, quat, th
        q = np.r_[p, quat[1:], quat[0], th]
        mujoco.mj_forward(mm, md)
        pin.framesForwardKinematics(pm, pd, q)
        for leg in "rl":
            for point in ("toe", "mid", "heel", "ankle"):
                name = f"{point}_{leg}"
                np.testing.assert_allclose(md.site(name).xpos, pd.oMf[pm.getFrameId(name)].translation, atol=1e-9)
        M = np.zeros((16, 16))
        mujoco.mj_fullM(mm, md, M)
        H = pin.crba(pm, pd, q)
        T = np.eye(16)
        T[:3, :3] = pd.oMi[1].rotation          # MuJoCo's linear base velocity is in world, pinocchio's in base
        assert np.abs(T.T @ M @ T - H).max() <= 1e-6 * np.abs(H).max()
