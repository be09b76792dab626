"""Closed-form leg kinematics (eqs 2.8-2.86) against pinocchio and finite differences."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from bruce.model.kinematics import (FOOT_POINTS, LegKinematics, fk, kin_params, leg_fk, leg_fk_jac, leg_fk_jac_dot,
                                    leg_index)
from bruce.model.limits import LegLimits
from bruce.model.pin_model import build_model


def random_legs(robot, n, seed=0, knee_nonpositive=False):
    """Leg configurations uniform within the joint limits (ankle within its knee-dependent range)."""
    L = LegLimits.from_robot(robot)
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        th = rng.uniform(L.lower, L.upper)
        if knee_nonpositive:
            th[3] = rng.uniform(L.lower[3], 0.0)
        lo, hi = L.ankle_range(th[3])
        th[4] = rng.uniform(lo, hi)
        out.append(th)
    return out


def _outputs():
    return (np.zeros((4, 3)), np.zeros((3, 3)), np.zeros((4, 3, 5)), np.zeros((3, 5)), np.zeros((4, 3, 5)),
            np.zeros((3, 5)))


@pytest.mark.parametrize("leg", ["r", "l"])
def test_fk_matches_pinocchio_to_1e9(robot, leg):
    m = build_model(robot)
    d = m.createData()
    kin = kin_params(robot)
    k = leg_index(leg)
    p, R = np.zeros((4, 3)), np.zeros((3, 3))
    q = pin.neutral(m)
    for th in random_legs(robot, 200, seed=k):
        q[7 + 5 * k:12 + 5 * k] = th
        pin.framesForwardKinematics(m, d, q)
        leg_fk(th, kin, k, p, R)
        for i, name in enumerate(FOOT_POINTS):
            f = d.oMf[m.getFrameId(f"{name}_{leg}")]
            assert np.abs(f.translation - p[i]).max() < 1e-9
            assert np.abs(f.rotation - R).max() < 1e-9


def test_fk_nominal_pose_is_straight_legs_below_hips(robot):
    k = robot.kin
    out = fk(robot, "r", robot.joints.straight)
    np.testing.assert_allclose(out["ankle"], [k.hx, -k.hy, -k.hz - k.a3 - k.a4], atol=1e-12)
    np.testing.assert_allclose(out["toe"], [k.hx + k.a_toe, -k.hy, -k.hz - k.a3 - k.a4 - k.a5], atol=1e-12)
    np.testing.assert_allclose(out["heel"], [k.hx - k.a_heel, -k.hy, -k.hz - k.a3 - k.a4 - k.a5], atol=1e-12)
    np.testing.assert_allclose(out["R"], np.eye(3), atol=1e-12)
    left = fk(robot, "l", robot.joints.straight)
    assert left["mid"][1] == pytest.approx(k.hy)


@pytest.mark.parametrize("leg", [0, 1])
def test_jacobians_match_finite_differences(robot, leg):
    kin = kin_params(robot)
    p, R, Jv, Jw, dJv, dJw = _outputs()
    pp, pm, Rp, Rm = np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((3, 3)), np.zeros((3, 3))
    eps = 1e-6
    for th in random_legs(robot, 50, seed=10 + leg):
        leg_fk_jac(th, kin, leg, p, R, Jv, Jw)
        for j in range(5):
            e = np.zeros(5)
            e[j] = eps
            leg_fk(th + e, kin, leg, pp, Rp)
            leg_fk(th - e, kin, leg, pm, Rm)
            np.testing.assert_allclose((pp - pm) / (2 * eps), Jv[:, :, j], atol=1e-8)
            W = (Rp - Rm) / (2 * eps) @ R.T          # skew(w) for a unit rate of joint j
            np.testing.assert_allclose(W, -W.T, atol=1e-8)
            np.testing.assert_allclose([W[2, 1], W[0, 2], W[1, 0]], Jw[:, j], atol=1e-8)


@pytest.mark.parametrize("leg", [0, 1])
def test_jacobian_time_derivatives_match_finite_differences(robot, leg):
    kin = kin_params(robot)
    p, R, Jv, Jw, dJv, dJw = _outputs()
    _, _, Jp, Jwp, _, _ = _outputs()
    _, _, Jm, Jwm, _, _ = _outputs()
    rng = np.random.default_rng(20 + leg)
    eps = 1e-6
    for th in random_legs(robot, 50, seed=30 + leg):
        td = rng.normal(scale=3.0, size=5)
        leg_fk_jac_dot(th, td, kin, leg, p, R, Jv, Jw, dJv, dJw)
        leg_fk_jac(th + eps * td, kin, leg, p, R, Jp, Jwp)
        leg_fk_jac(th - eps * td, kin, leg, p, R, Jm, Jwm)
        np.testing.assert_allclose((Jp - Jm) / (2 * eps), dJv, atol=1e-7)
        np.testing.assert_allclose((Jwp - Jwm) / (2 * eps), dJw, atol=1e-7)


def test_jacobian_dot_is_linear_in_rates_and_zero_at_rest(robot):
    kin = kin_params(robot)
    p, R, Jv, Jw, dJv, dJw = _outputs()
    th = random_legs(robot, 1, seed=3)[0]
    leg_fk_jac_dot(th, np.zeros(5), kin, 0, p, R, Jv, Jw, dJv, dJw)
    assert np.abs(dJv).max() == 0 and np.abs(dJw).max() == 0
    td = np.arange(1.0, 6.0)
    leg_fk_jac_dot(th, td, kin, 0, p, R, Jv, Jw, dJv, dJw)
    d1, w1 = dJv.copy(), dJw.copy()
    leg_fk_jac_dot(th, 2 * td, kin, 0, p, R, Jv, Jw, dJv, dJw)
    np.testing.assert_allclose(dJv, 2 * d1, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(dJw, 2 * w1, rtol=1e-12, atol=1e-15)


def test_leg_kinematics_object_matches_kernels(robot):
    lk = LegKinematics(robot, "l")
    th = random_legs(robot, 1, seed=5)[0]
    td = np.ones(5)
    lk.update(th, td)
    p, R, Jv, Jw, dJv, dJw = _outputs()
    leg_fk_jac_dot(th, td, kin_params(robot), 1, p, R, Jv, Jw, dJv, dJw)
    for a, b in ((lk.p, p), (lk.R, R), (lk.Jv, Jv), (lk.Jw, Jw), (lk.dJv, dJv), (lk.dJw, dJw)):
        np.testing.assert_array_equal(a, b)


def test_fk_rejects_wrong_shapes_and_legs(robot):
    with pytest.raises(ValueError):
        fk(robot, "r", [0.0, 1.0])
    with pytest.raises(ValueError):
        leg_index("middle")


def test_warm_up_loads_every_public_kernel():
    """After ``import bruce.model.warmup`` every numba kernel of the kinematics modules has a compiled signature, so
    a control loop never compiles (or loads from the cache) at its first call."""
    from numba.core.registry import CPUDispatcher

    import bruce.model.warmup as warmup
    from bruce.model import actuator, ik, kinematics, limits, wholebody

    assert warmup.warm_up()["seconds"] == 0.0          # idempotent: already done at import
    for mod in (kinematics, ik, limits, actuator, wholebody):
        for name, f in vars(mod).items():
            if isinstance(f, CPUDispatcher) and f.__module__ == mod.__name__ and not name.startswith("_"):
                assert f.signatures, f"{mod.__name__}.{name} not warmed up"
