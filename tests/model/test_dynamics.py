"""RobotDynamics (pinocchio wrapper) against MuJoCo and finite differences."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from bruce.model.dynamics import _OUT_LAYOUT, RobotDynamics, q_from_mujoco, v_from_mujoco
from bruce.model.mjcf import build_mujoco_model
from bruce.model.structure import R_5F


def _random_state(robot, rng):
    th = rng.uniform(robot.joints.lower, robot.joints.upper, size=(2, 5)).ravel()
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    qpos = np.r_[rng.normal(size=3) * 0.2, quat, th]
    qvel = rng.normal(size=16)
    return qpos, qvel


@pytest.mark.parametrize("points", ["pinocchio", "closed_form"])
def test_model_terms_match_mujoco(robot, points):
    dyn = RobotDynamics(robot, points=points)
    mm = build_mujoco_model(robot)
    md = mujoco.MjData(mm)
    rng = np.random.default_rng(1)
    for _ in range(20):
        qpos, qvel = _random_state(robot, rng)
        md.qpos[:], md.qvel[:] = qpos, qvel
        mujoco.mj_forward(mm, md)
        mujoco.mj_subtreeVel(mm, md)
        q, v = q_from_mujoco(qpos), v_from_mujoco(qpos, qvel)
        dyn.update(q, v)
        R = dyn.R_wb
        np.testing.assert_allclose(R, md.body("base").xmat.reshape(3, 3), atol=1e-12)
        T = np.eye(16)
        T[:3, :3] = R                                         # qvel = T v
        M = np.zeros((16, 16))
        mujoco.mj_fullM(mm, md, M)
        np.testing.assert_allclose(T.T @ M @ T, dyn.H, atol=1e-9 * np.abs(dyn.H).max())
        # nle: H vd + nle = T^T (M qacc + bias) with qacc = T vd + Tdot v, Tdot v = [R (w x v_b); 0]
        Tdv = np.zeros(16)
        Tdv[:3] = R @ np.cross(v[3:6], v[:3])
        np.testing.assert_allclose(T.T @ (md.qfrc_bias + M @ Tdv), dyn.Cv_G, atol=1e-9 * np.abs(dyn.Cv_G).max())
        # CoM and momentum
        np.testing.assert_allclose(dyn.p_com, md.subtree_com[1], atol=1e-12)
        mass = mm.body_subtreemass[1]
        np.testing.assert_allclose(dyn.v_com, md.subtree_linvel[1], atol=1e-10)
        h = dyn.A_G @ v
        np.testing.assert_allclose(h[:3], mass * md.subtree_linvel[1], atol=1e-10)
        np.testing.assert_allclose(h[3:], md.subtree_angmom[1], atol=1e-10)
        # contact and ankle points: positions and world Jacobians
        jacp = np.zeros((3, 16))
        jacr = np.zeros((3, 16))
        for i, name in enumerate(dyn.contact_names):
            np.testing.assert_allclose(dyn.p_c[i], md.site(name).xpos, atol=1e-12)
            mujoco.mj_jacSite(mm, md, jacp, None, md.site(name).id)
            np.testing.assert_allclose(dyn.J_c[i], jacp @ T, atol=1e-10)
        for i, leg in enumerate("rl"):
            sid = md.site(f"ankle_{leg}").id
            np.testing.assert_allclose(dyn.p_a[i], md.site_xpos[sid], atol=1e-12)
            mujoco.mj_jacSite(mm, md, jacp, jacr, sid)
            np.testing.assert_allclose(dyn.J_a[i], jacp @ T, atol=1e-10)
            np.testing.assert_allclose(dyn.J_w_f[i], jacr @ T, atol=1e-10)
            np.testing.assert_allclose(dyn.R_f[i], md.site_xmat[sid].reshape(3, 3) @ R_5F, atol=1e-12)


@pytest.mark.parametrize("points", ["pinocchio", "closed_form"])
def test_drift_terms_by_finite_differences(robot, points):
    """Jdv = d/dt (J v) along q(t) = integrate(q, v t) (zero generalized acceleration); same for A_G_dot v."""
    dyn = RobotDynamics(robot, points=points)
    m = dyn.model
    rng = np.random.default_rng(2)
    eps = 1e-6
    for _ in range(10):
        qpos, qvel = _random_state(robot, rng)
        q, v = q_from_mujoco(qpos), v_from_mujoco(qpos, qvel)
        res = {}
        for s in (-1, 1):
            dyn.update(pin.integrate(m, q, s * eps * v), v)
            res[s] = (np.einsum("kij,j->ki", dyn.J_c, v), np.einsum("kij,j->ki", dyn.J_a, v),
                      np.einsum("kij,j->ki", dyn.J_w_f, v), dyn.A_G @ v)
        dyn.update(q, v)
        fd = [(a - b) / (2 * eps) for a, b in zip(res[1], res[-1])]
        for got, want in zip((dyn.Jdv_c, dyn.Jdv_a, dyn.Jdw_f, dyn.A_G_dot_v), fd):
            np.testing.assert_allclose(got, want, atol=1e-5 * (1 + np.abs(want).max()))


def test_declared_outputs_are_the_packed_layout(robot):
    """The outputs are views made by setattr from ``_OUT_LAYOUT``; the class declares them for the type checker. The
    two lists must stay one: a declared name missing from the layout would be an AttributeError in the loop."""
    declared = {n for n, t in RobotDynamics.__annotations__.items() if "ndarray" in str(t)}
    assert declared == {n for n, _ in _OUT_LAYOUT}
    dyn = RobotDynamics(robot, points="closed_form")
    assert all(getattr(dyn, n).shape == shape for n, shape in _OUT_LAYOUT)


def test_outputs_are_preallocated(robot):
    dyn = RobotDynamics(robot)
    ids = [id(dyn.H), id(dyn.J_c), id(dyn.A_G), id(dyn.p_com)]
    rng = np.random.default_rng(3)
    qpos, qvel = _random_state(robot, rng)
    dyn.update(q_from_mujoco(qpos), v_from_mujoco(qpos, qvel))
    assert ids == [id(dyn.H), id(dyn.J_c), id(dyn.A_G), id(dyn.p_com)]
    assert abs(dyn.mass - robot.mass_total) < 1e-12
    with pytest.raises(ValueError):
        RobotDynamics(robot, points="nope")


def test_packed_closed_form_update_equals_the_31_argument_kernel(robot):
    """Session 6: closed_form_update on the packed buffers writes what _closed_form_terms writes into separate
    arrays, bit for bit."""
    from bruce.model.dynamics import _OUT_LAYOUT, _WB_LAYOUT, RobotDynamics, _closed_form_terms

    rng = np.random.default_rng(8)
    dyn = RobotDynamics(robot, points="closed_form")
    q = np.r_[0.01, -0.02, 0.4, rng.normal(size=4), np.tile([0.0, 0.1, 0.4, -0.9, 0.5], 2)]
    q[3:7] /= np.linalg.norm(q[3:7])
    dyn.update(q, rng.normal(size=16))
    out = {name: np.zeros(shape) for name, shape in _OUT_LAYOUT}
    wb = {name: np.zeros(shape) for name, shape in _WB_LAYOUT}
    out["q"][:], out["v"][:] = dyn.q, dyn.v
    c_leg = np.array([0, 0, 1, 1], dtype=np.int64)            # CONTACT_POINTS: toe_r, heel_r, toe_l, heel_l
    c_pt = np.array([0, 2, 0, 2], dtype=np.int64)
    o = out
    _closed_form_terms(dyn._M, dyn._nle, dyn._Ag, dyn._com0, o["q"], o["v"], dyn._wb.kin, c_leg, c_pt, o["H"],
                       o["Cv_G"], o["A_G"], o["p_com"], o["p_wb"], o["R_wb"], wb["p"], wb["J"], wb["Jdv"], wb["R"],
                       wb["Jw"], wb["Jdw"], o["p_c"], o["J_c"], o["Jdv_c"], o["p_a"], o["J_a"], o["Jdv_a"], o["p_m"],
                       o["R_f"], o["J_w_f"], o["Jdw_f"])
    for name in out:
        if name not in ("A_G_dot_v", "v_com"):                # the two BLAS products, outside the kernel
            assert np.array_equal(getattr(dyn, name), out[name]), name
