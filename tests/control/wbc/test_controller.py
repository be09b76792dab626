"""WBC unit tests without the simulator: QP pattern and update validation, torques, fallbacks, safe commands."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.enums import Phase
from bruce.control.estimator import Estimator, load_estimator_params
from bruce.control.wbc import MODE_DAMPING, MODE_PD, WbcReferences, WholeBodyController, load_wbc_params
from bruce.control.wbc import command as wbc_command
from bruce.control.wbc.params import parse_wbc_params, torque_limit
from bruce.control.wbc.qp import WbcQP
from bruce.config import load_toml
from bruce.errors import ConfigError
from bruce.model.actuator import actuator_from_joint_torque

G = 9.81


def _state(robot, legs=None, contacts=True, t=0.0, est=None):
    """An EstimatorOutput for a static robot with both legs at ``legs`` (default: the standing pose)."""
    legs = robot.joints.stand if legs is None else np.asarray(legs, float)
    est = est or Estimator(robot, load_estimator_params())
    return est.step(t, np.array([0.0, 0.0, G]), np.zeros(3), np.tile(legs, 2), np.zeros(10),
                    np.full(4, contacts, dtype=bool))


def _finite(cmd):
    return all(np.all(np.isfinite(a)) for a in (cmd.tau_ff, cmd.q_ref, cmd.dq_ref, cmd.kp, cmd.kd))


def test_modes_match_the_simulator_driver():
    from bruce.sim import driver

    assert (wbc_command.MODE_DAMPING, wbc_command.MODE_TORQUE, wbc_command.MODE_PD) == \
        (driver.MODE_DAMPING, driver.MODE_TORQUE, driver.MODE_PD)


def test_config_table_4_1(robot):
    p = load_wbc_params()
    from bruce.control.wbc.params import ROWS

    d = p.phases[int(Phase.DOUBLE)]
    np.testing.assert_allclose(d.kp[ROWS["linear_momentum"]], [50, 50, 200])
    np.testing.assert_allclose(d.fz_max, [100.0] * 4)
    rs = p.phases[int(Phase.RIGHT_STANCE)]
    np.testing.assert_allclose(rs.fz_max, [100.0, 100.0, 0.0, 0.0])
    # swing-foot orientation rows: yaw weight 1 as [T4.1]; the pitch weight is 3 (documented deviation in wbc.toml,
    # the foot must land flat after a push: docs/dev/issue-6-push-tuning.md); roll never controlled
    np.testing.assert_allclose(rs.w[ROWS["swing_ori_l"]], [0, 3, 1])
    assert p.phases[int(Phase.FLIGHT)].fz_max.sum() == 0.0
    assert torque_limit(robot, p) == pytest.approx(min(10.5, 0.35 * 29.5))
    bad = load_toml("wbc")
    bad["qp"]["fz_min"] = 200.0
    with pytest.raises(ConfigError):
        parse_wbc_params(bad)


def test_static_standing_solution(robot):
    """Standing still: forces carry the weight, inside the pyramids, and the torques are consistent with (4.23)."""
    wbc = WholeBodyController(robot, load_wbc_params())
    o = _state(robot)
    ref = WbcReferences.hold(o)
    for k in range(5):
        o = _state(robot, t=0.002 * k)
        cmd = wbc.step(0.002 * k, o, ref)
    s = cmd.status
    assert s.solver_ok and not s.fallback and cmd.mode == MODE_PD
    f = cmd.forces
    assert f[:, 2].sum() == pytest.approx(wbc.dyn.weight, rel=0.02)
    mu = wbc.params.mu
    assert np.all(np.abs(f[:, :2]) <= mu * f[:, 2:3] + 1e-6)
    d = wbc.dyn
    gen = d.H @ cmd.qdd + d.Cv_G - sum(d.J_c[j].T @ f[j] for j in range(4))
    np.testing.assert_allclose(gen[:6], 0.0, atol=0.05)              # floating-base rows (QP tolerance)
    np.testing.assert_allclose(gen[6:], cmd.tau_ff, atol=1e-9)       # joint rows = the output torques (4.29)


def test_qp_detects_a_rejected_update(robot):
    """OSQP keeps the old matrices when an update breaks quasi-definiteness (dependency-notes.md): the residual check
    against our own matrices must flag the solve as failed."""
    p = load_wbc_params()
    qp = WbcQP(p.mu, p.osqp, p.residual_check)
    qp.P[:] = np.eye(28)
    qp.A[:6, :16] = np.eye(6, 16)
    qp.l[:6] = qp.u[:6] = 1.0
    assert qp.solve().ok
    qp.P[:] = -np.eye(28)                                   # not convex: OSQP rejects the update
    qp.q[:] = 1.0
    res = qp.solve()
    assert not res.ok
    qp.P[:] = np.eye(28)
    qp.P[3, 3] = np.nan                                     # non-finite: never pushed
    res = qp.solve()
    assert not res.ok and "invalid" in res.status


def test_solver_failure_falls_back(robot):
    """Every solve fails: last good torque for a few ticks, then gravity compensation + damping."""
    from bruce.control.wbc.qp import QPResult

    wbc = WholeBodyController(robot, load_wbc_params())
    o = _state(robot)
    ref = WbcReferences.hold(o)
    good = wbc.step(0.0, o, ref).tau_ff.copy()
    real_solve = wbc.qp.solve_packed       # the controller packs the QP in its task kernel, then solve_packed
    wbc.qp.solve_packed = lambda valid: QPResult(False, "maximum iterations reached", 7, 1000, np.inf, np.inf)
    hold = wbc.params.max_solver_fail_hold
    for k in range(1, hold + 3):
        cmd = wbc.step(0.002 * k, _state(robot, t=0.002 * k), ref)
        assert cmd.status.fallback and not cmd.status.solver_ok and _finite(cmd)
        assert np.all(cmd.kp == 0.0) and np.all(cmd.kd > 0.0)
        if k <= hold:
            np.testing.assert_allclose(cmd.tau_ff, good)
    # gravity compensation: close to the standing solution's torques
    assert np.abs(cmd.tau_ff - good).max() < 1.0
    assert cmd.status.solver_failures == hold + 2
    wbc.qp.solve_packed = real_solve
    cmd = wbc.step(0.002 * (hold + 3), o, ref)
    assert cmd.status.solver_ok and not cmd.status.fallback


def test_both_feet_off_the_ground_gives_damping(robot):
    """Phase says double stance but no foot switch closes (robot lifted): after no_contact_time_s the controller
    latches a damping command; before that it returns finite commands. reset() clears the latch."""
    wbc = WholeBodyController(robot, load_wbc_params())
    est = Estimator(robot, load_estimator_params())
    o = _state(robot, contacts=False, est=est)
    ref = WbcReferences.hold(o)
    n = int(wbc.params.no_contact_time_s / 0.002) + 5
    for k in range(n):
        o = _state(robot, contacts=False, t=0.002 * k, est=est)
        cmd = wbc.step(0.002 * k, o, ref)
        assert _finite(cmd)
    assert cmd.mode == MODE_DAMPING and cmd.status.safety_stop
    assert "contact" in cmd.status.safety_reason
    assert np.all(cmd.tau_ff == 0.0)
    wbc.reset()
    o = _state(robot, contacts=True, t=0.002 * n, est=est)
    assert wbc.step(0.002 * n, o, ref).mode == MODE_PD


def test_single_stance_friction_coefficient(robot):
    """Single stance uses qp.friction_mu_single, the other phases qp.friction_mu; the controller blends between them
    over the phase ramp and the QP's friction rows follow (the stance contact forces stay inside the pyramid)."""
    p = load_wbc_params()
    assert p.phases[int(Phase.RIGHT_STANCE)].mu == p.phases[int(Phase.LEFT_STANCE)].mu == p.mu_single
    assert p.phases[int(Phase.DOUBLE)].mu == p.phases[int(Phase.FLIGHT)].mu == p.mu != p.mu_single
    wbc = WholeBodyController(robot, load_wbc_params())
    o = _state(robot)
    ref = WbcReferences.hold(o)
    wbc.step(0.0, o, ref)
    assert wbc.qp.mu == p.mu
    ref.phase = int(Phase.RIGHT_STANCE)
    for k in range(1, 20):                      # 38 ms > ramp_s
        cmd = wbc.step(0.002 * k, _state(robot, t=0.002 * k), ref)
    assert wbc.qp.mu == pytest.approx(p.mu_single)
    assert wbc.qp.A[6, 16 + 2] == pytest.approx(-p.mu_single)   # first friction row of toe_r: fx - mu fz <= 0
    f = cmd.forces[:2]
    assert np.all(np.abs(f[:, :2]) <= p.mu_single * f[:, 2:3] + 1e-2)
    bad = load_toml("wbc")
    bad["qp"]["friction_mu_single"] = 0.0
    with pytest.raises(ConfigError):
        parse_wbc_params(bad)


def test_flight_phase_is_a_valid_qp(robot):
    """Flight: no contact forces allowed, the QP is still feasible (free fall), the swing tasks drive both legs."""
    wbc = WholeBodyController(robot, load_wbc_params())
    o = _state(robot, contacts=False)
    ref = WbcReferences.hold(o)
    ref.phase = int(Phase.FLIGHT)
    for k in range(10):
        cmd = wbc.step(0.002 * k, o, ref)
    assert cmd.status.solver_ok and _finite(cmd)
    np.testing.assert_allclose(cmd.forces, 0.0, atol=1e-2)       # OSQP eps 1e-3
    # the base falls freely: its vertical acceleration is about -g (world z = R v-dot, R = I)
    assert cmd.qdd[2] == pytest.approx(-G, abs=0.5)


def test_singular_straight_legs(robot):
    """Straight knees (a kinematic singularity of the legs): finite, limited command, no exception."""
    wbc = WholeBodyController(robot, load_wbc_params())
    o = _state(robot, legs=robot.joints.straight)
    ref = WbcReferences.hold(o)
    ref.p_com[2] += 0.05                                   # ask for an unreachable height
    for phase in (Phase.DOUBLE, Phase.RIGHT_STANCE, Phase.FLIGHT):
        ref.phase = int(phase)
        ref.p_ankle[:] = o.p_wa + [0.0, 0.0, 0.1]
        for k in range(5):
            cmd = wbc.step(0.01 * k, o, ref)
            assert _finite(cmd)
    kappa = np.zeros(10)
    actuator_from_joint_torque(cmd.tau_ff, kappa)
    assert np.abs(kappa).max() <= wbc.tau_max + 1e-9


def test_nan_state_gives_damping(robot):
    wbc = WholeBodyController(robot, load_wbc_params())
    o = _state(robot)
    ref = WbcReferences.hold(o)
    o.v[3] = np.nan
    cmd = wbc.step(0.0, o, ref)
    assert cmd.mode == MODE_DAMPING and _finite(cmd)


def test_torque_saturation_is_counted(robot):
    """Huge swing-foot accelerations in flight saturate the actuators: torques are clamped in actuator space and
    counted."""
    wbc = WholeBodyController(robot, load_wbc_params())
    o = _state(robot, contacts=False)
    ref = WbcReferences.hold(o)
    ref.phase = int(Phase.FLIGHT)
    ref.a_ankle[:] = [[500.0, 0.0, 500.0], [-500.0, 0.0, 500.0]]
    cmd = wbc.step(0.0, o, ref)
    kappa = np.zeros(10)
    actuator_from_joint_torque(cmd.tau_ff, kappa)
    assert cmd.status.saturated > 0 and cmd.status.saturation_ticks == 1
    assert np.abs(kappa).max() <= wbc.tau_max + 1e-9


def test_kernel_log3_matches_pinocchio():
    import pinocchio as pin

    from bruce.control.wbc.kernels import log3

    rng = np.random.default_rng(4)
    out = np.zeros(3)
    axes = rng.normal(size=(40, 3))
    angles = np.r_[rng.uniform(0, np.pi, 30), [0.0, 1e-9, 1e-5, np.pi - 1e-3, np.pi - 1e-6, np.pi, 2.0, 3.0, 3.1, 0.5]]
    for ax, th in zip(axes, angles):
        w = ax / np.linalg.norm(ax) * th
        R = pin.exp3(w)
        log3(R, out)
        ref = pin.log3(R)
        if th > np.pi - 1e-5:              # at pi, +-axis are the same rotation
            np.testing.assert_allclose(pin.exp3(out), R, atol=1e-6)
        else:
            np.testing.assert_allclose(out, ref, atol=1e-6)


def test_swing_ik_implementations_agree(robot):
    """Closed-form IK (+ its one-kernel world-reference path) and the pinocchio Newton IK reproduce a known pose and
    give the same joint velocities."""
    import pinocchio as pin

    from bruce.control.rotations import exp3, yaw_of
    from bruce.control.wbc.swing_ik import ClosedFormSwingIK, PinocchioSwingIK
    from bruce.model.pin_model import build_model, neutral_q

    cf, pn = ClosedFormSwingIK(robot), PinocchioSwingIK(robot, iterations=20)
    m = build_model(robot)
    d = m.createData()
    rng = np.random.default_rng(6)
    for leg in (0, 1):
        for _ in range(4):
            th = np.asarray(robot.joints.stand) + rng.normal(0, 0.1, 5)
            q = neutral_q(robot)
            q[7 + 5 * leg:12 + 5 * leg] = th
            pin.framesForwardKinematics(m, d, q)
            f = d.oMf[m.getFrameId("ankle_" + "rl"[leg])]
            a, b = np.zeros(5), np.zeros(5)
            assert cf.solve(leg, f.translation.copy(), f.rotation.copy(), np.asarray(robot.joints.stand), a)
            assert pn.solve(leg, f.translation.copy(), f.rotation.copy(), np.asarray(robot.joints.stand), b)
            np.testing.assert_allclose(a, th, atol=1e-9)
            np.testing.assert_allclose(b, th, atol=1e-4)
            va, vb = np.zeros(5), np.zeros(5)
            v_ab, w_bf = np.array([0.1, 0.2, -0.1]), np.array([0.0, 0.3, 0.5])
            cf.velocity(leg, th, v_ab, w_bf, va)
            pn.velocity(leg, th, v_ab, w_bf, vb)
            np.testing.assert_allclose(va, vb, atol=1e-9)
            # world-reference kernel: base rotated/moving, foot target = this pose (yaw/pitch of the foot x axis)
            R_wb = exp3(rng.normal(0, 0.1, 3))
            p_wb = rng.normal(0, 0.1, 3)
            v_wb, w_bb = rng.normal(0, 0.2, 3), rng.normal(0, 0.3, 3)
            R_wf = R_wb @ f.rotation
            x = R_wf[:, 0]
            yaw, pitch = yaw_of(R_wf), float(np.arctan2(-x[2], np.hypot(x[0], x[1])))
            p_ref = p_wb + R_wb @ f.translation
            v_ref = rng.normal(0, 0.2, 3)
            t_k, dt_k = np.zeros(5), np.zeros(5)
            assert cf.references(leg, R_wb, p_wb, v_wb, w_bb, p_ref, v_ref, yaw, 0.4, pitch, t_k, dt_k)
            np.testing.assert_allclose(t_k, th, atol=1e-6)
            v_ab = R_wb.T @ (v_ref - v_wb) - np.cross(w_bb, f.translation)
            w_bf = R_wb.T @ np.array([0.0, 0.0, 0.4]) - w_bb
            cf.velocity(leg, th, v_ab, w_bf, va)
            np.testing.assert_allclose(dt_k, va, atol=1e-6)


def test_per_gait_tables_override_only_their_tasks(robot):
    """``[gait.run.phase.*]`` replaces the named tasks for running only; every other gait and task keeps the base
    table, and the controller switches to the gait's table when the references carry its id."""
    from bruce.control.gaits import gait_id
    from bruce.control.wbc.params import ROWS

    p = load_wbc_params()
    run, walk, rs = gait_id("run"), gait_id("walk"), int(Phase.RIGHT_STANCE)
    base, tr = p.table(walk, rs), p.table(run, rs)
    assert base is p.phases[rs] and p.table(0, rs) is base
    torso = ROWS["torso"]
    assert tr.kd[torso][0] > base.kd[torso][0]                   # running: more torso roll damping
    other = np.ones(len(base.w), bool)
    other[torso] = False
    np.testing.assert_array_equal(tr.w[other], base.w[other])
    np.testing.assert_array_equal(tr.kd[other], base.kd[other])
    assert p.table(run, int(Phase.DOUBLE)) is p.phases[int(Phase.DOUBLE)]   # not overridden: the base table
    wbc = WholeBodyController(robot, p)
    o = _state(robot)
    ref = WbcReferences.hold(o)
    ref.phase, ref.gait = rs, run
    for k in range(20):                                          # 40 ms > ramp_s
        wbc.step(0.002 * k, _state(robot, t=0.002 * k), ref)
    np.testing.assert_allclose(wbc._kd, tr.kd)
    for name, bad_table in (("skate", {"phase": {}}), ("run", {"phase": {"stance": {}}}),
                            ("run", {"phase": {"flight": {"torque": {"w": [1, 1, 1]}}}})):
        bad = load_toml("wbc")
        bad["gait"] = {name: bad_table}
        with pytest.raises(ConfigError):
            parse_wbc_params(bad)
