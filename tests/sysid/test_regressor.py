"""bruce.sysid: parameter representation, regressor, perturbation, excitation series, structural identifiability."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from bruce.config import LinkInertia
from bruce.model.pin_model import build_model
from bruce.sysid.excitation import FourierTrajectory, both_legs, random_trajectory
from bruce.sysid.params import (BODY_NAMES, N_PARAMS, is_consistent, link_to_params, params_from_pseudo,
                                params_to_link, pseudo_inertia, robot_bodies, robot_params)
from bruce.sysid.perturb import perturb_robot
from bruce.sysid.regressor import FixedBaseRegressor, body_columns, identifiable_basis, identified_bodies
from bruce.sysid.run import quintic_blend
from bruce.sysid.settings import load_sysid_settings


def _states(robot, n, seed=0):
    rng = np.random.default_rng(seed)
    q = rng.uniform(np.tile(robot.joints.lower, 2), np.tile(robot.joints.upper, 2), size=(n, 10))
    return q, rng.normal(scale=2.0, size=(n, 10)), rng.normal(scale=10.0, size=(n, 10))


def test_param_roundtrips(robot):
    for name, li in robot_bodies(robot).items():
        p = link_to_params(li)
        assert np.allclose(params_from_pseudo(pseudo_inertia(p)), p, atol=1e-15)
        if li.mass > 0:
            back = params_to_link(p)
            assert back.mass == pytest.approx(li.mass)
            assert np.allclose(back.com, li.com, atol=1e-12)
            assert np.allclose(back.inertia, li.inertia, atol=1e-12)
            assert is_consistent(p), name
    # same order as pinocchio's dynamic parameters
    model = build_model(robot)
    pin_pi = np.concatenate([model.inertias[i].toDynamicParameters() for i in range(1, model.njoints)])
    assert np.allclose(robot_params(robot), pin_pi, atol=1e-14)


def test_inconsistent_body_detected():
    p = link_to_params(LinkInertia(1.0, np.zeros(3), np.diag([1.0, 1.0, 3.0])))  # violates Ixx + Iyy >= Izz
    assert not is_consistent(p)
    assert not is_consistent(-link_to_params(LinkInertia(1.0, np.zeros(3), np.eye(3))))


def test_regressor_matches_rnea(robot):
    truth = perturb_robot(robot, 5)
    reg = FixedBaseRegressor.from_robot(robot)
    model = build_model(truth)
    data = model.createData()
    q, dq, ddq = _states(robot, 5)
    pred = reg.torques(robot_params(truth), q, dq, ddq)
    for k in range(5):
        qf = np.concatenate([reg.q_base, q[k]])
        tau = pin.rnea(model, data, qf, np.r_[np.zeros(6), dq[k]], np.r_[np.zeros(6), ddq[k]])
        assert np.allclose(pred[k], tau[6:], atol=1e-12)


def test_perturbation(robot):
    a, b = perturb_robot(robot, 7), perturb_robot(robot, 7)
    assert all(np.array_equal(link_to_params(a.links[k]), link_to_params(b.links[k])) for k in a.links)
    c = perturb_robot(robot, 8)
    assert not np.allclose(robot_params(a), robot_params(c))
    for name, li in robot_bodies(robot).items():
        lp = robot_bodies(a)[name]
        if li.mass == 0:
            assert lp.mass == 0
            continue
        assert 0.8 <= lp.mass / li.mass <= 1.2
        assert np.linalg.norm(lp.com - li.com) == pytest.approx(0.01)
        assert is_consistent(link_to_params(lp))
        S = lambda I: 0.5 * np.trace(I) * np.eye(3) - I  # noqa: E731
        ratio = np.linalg.eigvalsh(S(lp.inertia)) / np.linalg.eigvalsh(S(li.inertia))
        assert np.all(ratio > 0.5 - 1e-9) and np.all(ratio < 2 + 1e-9)


def _point_mass(m, p):
    return np.array([m, *(m * p), *(m * np.array([p[1] ** 2 + p[2] ** 2, -p[0] * p[1], p[0] ** 2 + p[2] ** 2,
                                                -p[0] * p[2], -p[1] * p[2], p[0] ** 2 + p[1] ** 2]))])


def test_point_mass_on_joint_axis_is_invisible(robot):
    """Why per-link masses cannot be identified from joint torques: a point mass on the knee axis gives the same
    torques whether it belongs to the thigh or the shank (and likewise for every revolute joint)."""
    reg = FixedBaseRegressor.from_robot(robot)
    s_axis = 0.013
    d = np.zeros(N_PARAMS * len(BODY_NAMES))
    i_thigh, i_shank = BODY_NAMES.index("hip_pitch_r"), BODY_NAMES.index("knee_r")
    d[i_shank * 10:(i_shank + 1) * 10] = _point_mass(0.02, np.array([0.0, 0.0, s_axis]))        # knee frame
    d[i_thigh * 10:(i_thigh + 1) * 10] = -_point_mass(0.02, np.array([robot.kin.a3, 0.0, s_axis]))  # thigh frame
    q, dq, ddq = _states(robot, 20, seed=1)
    Y = reg.stack(q, dq, ddq)
    assert np.abs(Y @ d).max() < 1e-12
    # a point mass OFF the axis is seen
    d2 = d.copy()
    d2[i_shank * 10:(i_shank + 1) * 10] = _point_mass(0.02, np.array([0.01, 0.0, s_axis]))
    assert np.abs(Y @ d2).max() > 1e-4


def test_identifiable_rank(robot):
    """Per leg: hip yaw only I_zz about its axis (1), thigh/shank/foot 30 - 3 (knee) - 3 (ankle) - 1 (point mass at
    the hip centre, shared with the hip yaw link through the massless roll link) = 23: 24 per leg."""
    reg = FixedBaseRegressor.from_robot(robot)
    names = identified_bodies(robot)
    assert "body" not in names and all(not n.startswith("hip_roll") for n in names)
    assert identifiable_basis(reg, robot, names).shape == (80, 48)
    # with the hanger wrench rows the torso enters: 59 of 90 combinations, among them the total mass
    assert identifiable_basis(reg, robot, identified_bodies(robot, legs_only=False), wrench=True).shape == (90, 59)


def test_fourier_derivatives_and_periodicity(robot):
    rng = np.random.default_rng(0)
    tr = both_legs(0.4, robot.joints.stand, rng.normal(size=(5, 3)) * 0.2, rng.normal(size=(5, 3)) * 0.2)
    t = np.linspace(0, 2.5, 11)
    h = 1e-6
    q, dq, ddq = tr.evaluate(t)
    qp, dqp, _ = tr.evaluate(t + h)
    qm, dqm, _ = tr.evaluate(t - h)
    assert np.allclose((qp - qm) / (2 * h), dq, atol=1e-6)
    assert np.allclose((dqp - dqm) / (2 * h), ddq, atol=1e-5)
    q2, _, _ = tr.evaluate(t + tr.period)
    assert np.allclose(q, q2, atol=1e-12)
    # left leg = right leg half a period later
    ql, _, _ = tr.evaluate(t + tr.period / 2)
    assert np.allclose(q[:, 5:], ql[:, :5], atol=1e-12)
    back = FourierTrajectory.from_dict(tr.to_dict())
    assert np.array_equal(back.a, tr.a) and back.f0 == tr.f0


def test_random_validation_trajectory_within_limits(robot):
    from bruce.model.limits import LegLimits

    s = load_sysid_settings().excitation
    tr = random_trajectory(robot, s, seed=3)
    q, dq, _ = tr.evaluate(np.linspace(0, tr.period, 300))
    lim = LegLimits.from_robot(robot)
    assert all(lim.within(row[i:i + 5]) for row in q for i in (0, 5))
    assert np.abs(dq).max() <= s.max_velocity


def test_quintic_blend_boundaries():
    q0, v0, a0 = np.array([0.0, 1.0]), np.array([0.0, 0.5]), np.array([0.0, -1.0])
    q1, v1, a1 = np.array([1.0, -1.0]), np.array([2.0, 0.0]), np.array([3.0, 0.0])
    q, v, a = quintic_blend(q0, v0, a0, q1, v1, a1, 1.5, np.array([0.0, 1.5]))
    assert np.allclose([q[0], v[0], a[0]], [q0, v0, a0]) and np.allclose([q[1], v[1], a[1]], [q1, v1, a1])


def test_body_columns():
    assert list(body_columns(["knee_r"])) == list(range(BODY_NAMES.index("knee_r") * 10,
                                                         BODY_NAMES.index("knee_r") * 10 + 10))
