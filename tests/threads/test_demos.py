"""bruce.threads.demos: the chapter 2 demos as components: what they write to ``command_joints`` from ``state`` and
``joints`` records (PD mode, the demos' gains, a 10 ms deadline), stepped directly without a runner.

(The demos walking / balancing in MuJoCo: tests/scenarios/test_gaits_demos.py.)"""

from __future__ import annotations

import numpy as np
import pytest

from bruce.control.wbc.command import MODE_PD
from bruce.shm.schemas import JOINTS, STATE
from bruce.threads.demos import DEMO_PIPELINES, OpenLoopComponent, SeesawComponent, make_demo_components


def _inputs(robot):
    st, j = STATE.zeros(), JOINTS.zeros()
    st["R_wb"] = np.eye(3)
    j["q"] = np.tile(robot.joints.stand, 2)
    return {"state": st, "joints": j}


def test_seesaw_holds_the_standing_pose_with_its_gains_and_the_weight_fed_forward(robot):
    c = SeesawComponent(robot)
    inp = _inputs(robot)
    out = None
    for k in range(3):
        out = c.step(k, 1.0 + 0.002 * k, inp)["command_joints"]
    g = c.bal.gains
    assert int(out["mode"]) == MODE_PD
    np.testing.assert_allclose(out["q_ref"], np.tile(robot.joints.stand, 2), atol=1e-9)
    np.testing.assert_array_equal(out["dq_ref"], 0.0)
    assert float(out["kp"][0]) == g.joint_kp and float(out["kd"][0]) == g.joint_kd
    tau = c.bal.gravity_torques(inp["joints"]["q"], np.eye(3)) if g.gravity_ff else np.zeros(10)
    np.testing.assert_allclose(out["tau_ff"], tau)
    assert int(out["deadline_ns"]) == int(1.004 * 1e9) + 10_000_000


def test_openloop_starts_from_the_measured_joints_at_its_first_tick(robot):
    c = OpenLoopComponent(robot)
    inp = _inputs(robot)
    out = c.step(0, 2.0, inp)["command_joints"]
    assert c.walker.ready and c.walker._t0 == pytest.approx(2.0 + c.walker.params.start_delay)
    np.testing.assert_allclose(out["q_ref"], np.tile(robot.joints.stand, 2), atol=1e-3)
    np.testing.assert_array_equal(out["tau_ff"], 0.0)                  # no feed-forward in the open-loop demo
    assert float(out["kp"][0]) == c.walker.params.joint_kp


def test_a_demo_pipeline_is_estimation_then_the_demo(robot):
    assert DEMO_PIPELINES == ("seesaw", "openloop")
    comps = make_demo_components("seesaw", robot)
    assert [x.name for x in comps] == ["estimation", "seesaw"]
    assert comps[1].inputs == ("state", "joints") and comps[1].outputs == ("command_joints",)
