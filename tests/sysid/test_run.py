"""bruce.sysid.run: the hung robot's MJCF and the desired-trajectory schedule (blends, excitation and validation
segments), without running the identification simulation.

(The recorded data through the fit: tests/sysid/test_fit.py; the quintic blend's boundary values:
tests/sysid/test_regressor.py::test_quintic_blend_boundaries.)"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

from bruce.errors import ConfigError
from bruce.model.structure import all_joints
from bruce.sysid.excitation import FourierTrajectory
from bruce.sysid.run import RunSettings, hung_mjcf, schedule
from bruce.sysid.settings import load_sysid_settings

DT = 0.002


def _traj(robot, f0, seed):
    rng = np.random.default_rng(seed)
    return FourierTrajectory(f0, np.tile(robot.joints.stand, 2), 0.05 * rng.normal(size=(10, 2)),
                             0.05 * rng.normal(size=(10, 2)))


@pytest.fixture(scope="module")
def settings():
    return dataclasses.replace(load_sysid_settings().run, ramp_s=0.2, excitation_periods=2, validation_periods=1)


def test_schedule_segments_and_lengths(robot, settings):
    exc, val = _traj(robot, 2.0, 0), _traj(robot, 4.0, 1)
    q, dq, ddq, seg = schedule(robot, exc, val, settings, DT)
    n_ramp, n_exc, n_val = round(0.2 / DT), round(2 * 0.5 / DT), round(1 * 0.25 / DT)
    assert q.shape == dq.shape == ddq.shape == (len(seg), 10)
    assert len(seg) == 2 * n_ramp + n_exc + n_val
    np.testing.assert_array_equal(np.flatnonzero(np.diff(seg)) + 1, [n_ramp, n_ramp + n_exc, 2 * n_ramp + n_exc])
    assert list(seg[[0, n_ramp, n_ramp + n_exc, -1]]) == [0, 1, 0, 2]
    # starts at rest in the standing pose, reaches the excitation's start state smoothly
    np.testing.assert_allclose(q[0], np.tile(robot.joints.stand, 2))
    np.testing.assert_array_equal(dq[0], 0.0)
    q1, v1, _ = (x[0] for x in exc.evaluate(0.0))
    np.testing.assert_allclose(q[n_ramp], q1, atol=1e-12)
    np.testing.assert_allclose(dq[n_ramp], v1, atol=1e-12)
    assert np.abs(np.diff(q, axis=0)).max() < 0.01                  # no jump anywhere (2 ms steps)


def test_schedule_without_validation_has_no_segment_2(robot, settings):
    _, _, _, seg = schedule(robot, _traj(robot, 2.0, 0), None, settings, DT)
    assert set(np.unique(seg)) == {0, 1} and len(seg) == round(0.2 / DT) + round(1.0 / DT)


def test_hung_model_is_welded_at_the_height_with_the_hanger_sensors(robot):
    joints = {"armature": np.full(10, 0.003), "damping": np.full(10, 0.02), "frictionloss": np.full(10, 0.01)}
    m = mujoco.MjModel.from_xml_string(hung_mjcf(robot, 0.6, timestep=0.001, joints=joints))
    assert m.nq == m.nv == 10                                      # no free joint: only the legs move
    assert m.opt.timestep == 0.001 and "floor" not in [m.geom(i).name for i in range(m.ngeom)]
    np.testing.assert_allclose(m.body("base").pos, [0.0, 0.0, 0.6])
    assert {m.sensor(i).name for i in range(m.nsensor)} >= {"hang_force", "hang_torque"}
    for j in all_joints(robot):
        dof = m.jnt_dofadr[m.joint(j.name).id]
        assert (m.dof_armature[dof], m.dof_damping[dof], m.dof_frictionloss[dof]) == pytest.approx((0.003, 0.02, 0.01))


def test_run_settings_need_every_key():
    d = {k: 1 for k in RunSettings.KEYS}
    del d["hang_height"]
    with pytest.raises(ConfigError) as e:
        RunSettings.from_dict(d)
    assert "sysid.toml [run]" in str(e.value) and "hang_height" in str(e.value) and "\n" not in str(e.value)
