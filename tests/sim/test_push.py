"""Pushes on any link (bruce.sim.push) and their application by the MuJoCo driver at the link's COM."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bruce.sim.driver import MujocoDriver
from bruce.sim.push import PUSH_BODIES, Push, push_bodies, push_forces
from bruce.sim.settings import load_sim_settings


def test_push_forces_per_target_in_the_heading_frame():
    pushes = (Push(1.0, 10.0, 90.0, 0.1), Push(1.05, 5.0, 0.0, 0.1, "foot_l"), Push(3.0, 7.0, 180.0, 0.2, "foot_l"))
    targets = push_bodies(pushes)
    assert targets == ("torso", "foot_l")
    f = push_forces(pushes, targets, 1.06, np.pi / 2)           # heading 90 deg: forward is world +y
    assert np.allclose(f, [[-10.0, 0.0, 0.0], [0.0, 5.0, 0.0]], atol=1e-12)
    assert np.allclose(push_forces(pushes, targets, 1.2, 0.0), 0.0)     # both over, the third not yet
    assert np.allclose(push_forces(pushes, targets, 3.1, 0.0), [[0, 0, 0], [-7.0, 0, 0]], atol=1e-12)


def test_every_push_body_exists_in_the_generated_model(robot):
    drv = MujocoDriver(robot, load_sim_settings(), pushes=tuple(Push(0.0, 1.0, 0.0, 1.0, b) for b in PUSH_BODIES))
    ids = [mujoco.mj_name2id(drv.model, mujoco.mjtObj.mjOBJ_BODY, n) for n in PUSH_BODIES.values()]
    assert min(ids) > 0 and len(set(ids)) == len(ids)


@pytest.mark.parametrize("body", ["foot_r", "shank_l", "torso"])
def test_driver_applies_the_push_at_the_link_com_only(robot, body):
    """A 20 N push on one link while the robot stands damped: the force is on that body (xfrc_applied acts at its
    COM) and nowhere else, and the link's COM moves in the push direction relative to a run without it."""
    s = load_sim_settings()
    push = Push(0.0, 20.0, 90.0, 0.2, body)                   # to the left
    drv, ref = MujocoDriver(robot, s, pushes=(push,)), MujocoDriver(robot, s)
    k = mujoco.mj_name2id(drv.model, mujoco.mjtObj.mjOBJ_BODY, PUSH_BODIES[body])
    for _ in range(25):                                       # 50 ms
        drv.step()
        ref.step()
    f = drv.data.xfrc_applied[:, :3]
    R = drv.data.xmat[drv._base].reshape(3, 3)
    # the damped robot turns a little as it sags (the force was set before the last substep)
    yaw = np.arctan2(R[1, 0], R[0, 0])
    assert np.allclose(f[k], [-20.0 * np.sin(yaw), 20.0 * np.cos(yaw), 0.0], atol=0.05) and f[k, 1] > 19.0
    assert np.allclose(np.delete(f, k, axis=0), 0.0)
    dy = drv.data.xipos[k, 1] - ref.data.xipos[k, 1]
    assert dy > 1e-4
