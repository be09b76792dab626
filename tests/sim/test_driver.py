"""The MuJoCo driver's per-tick readings and writes (bruce.sim.driver): the contact forces computed once per physics
state equal the per-contact loop they replaced, and the push forces are written at every physics step."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bruce.sim.driver import MujocoDriver
from bruce.sim.push import Push, push_forces
from bruce.sim.settings import load_sim_settings


def contact_forces_loop(drv: MujocoDriver) -> np.ndarray:
    """The reference: the driver's former loop over ``data.contact[i]`` (normal force per foot geom)."""
    m, d = drv.model, drv.data
    f6 = np.zeros(6)
    out = np.zeros(4)
    for i in range(d.ncon):
        c = d.contact[i]
        for k, g in enumerate(drv._foot_geoms):
            if c.geom1 == g or c.geom2 == g:
                mujoco.mj_contactForce(m, d, i, f6)
                out[k] += abs(f6[0])
    return out


def test_contact_forces_equal_the_per_contact_loop_at_every_tick(robot):
    """The robot collapses damped (no command), so the contact set changes (feet leave, shins or torso may touch);
    at each tick the cached forces are the loop's bit for bit, the same array until the next physics step."""
    drv = MujocoDriver(robot, load_sim_settings())
    touching = 0
    for _ in range(300):
        drv.step()
        f = drv.contact_forces()
        assert np.array_equal(f, contact_forces_loop(drv))
        assert drv.contact_forces() is f                    # computed once per physics state
        with pytest.raises(ValueError):
            f[0] = 1.0                                      # read-only: a caller cannot corrupt the cache
        touching += bool(f.any())
    assert touching > 100
    before = drv.contact_forces()
    drv.reset()
    assert drv.contact_forces() is not before               # reset clears it
    assert np.array_equal(drv.contact_forces(), contact_forces_loop(drv))


def test_push_forces_are_written_at_every_physics_step(robot):
    """One physics step per tick (2 kHz control): after each step ``xfrc_applied`` holds ``push_forces`` at the
    step's start time and heading, during two overlapping pushes on two links, and zeros after them."""
    s = load_sim_settings(control_rate_hz=2000.0)
    assert s.substeps == 1
    pushes = (Push(0.004, 15.0, 90.0, 0.01), Push(0.008, 6.0, -30.0, 0.01, "foot_l"))
    drv = MujocoDriver(robot, s, pushes=pushes)
    ids = drv._push_ids
    active = 0
    for _ in range(60):                                     # 30 ms: before, during, after the pushes
        t = drv.data.time
        R = drv.data.xmat[drv._base].reshape(3, 3)
        want = push_forces(pushes, drv._push_targets, t, float(np.arctan2(R[1, 0], R[0, 0])))
        drv.step()
        assert np.array_equal(drv.data.xfrc_applied[ids, :3], want)
        active += bool(want.any())
    assert active >= 27                                     # ~28 steps of 0.5 ms: the union of [4, 18) ms
    assert not drv.data.xfrc_applied.any()
