"""bruce.sysid.params: the 10 inertial parameters (origin-referenced, pinocchio's order) and the pseudo-inertia.

(Round trips over every body of the robot and the inconsistent-body checks are asserted by
tests/sysid/test_regressor.py::test_param_roundtrips and ::test_inconsistent_body_detected.)"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from bruce.config import LinkInertia
from bruce.model.pin_model import build_model
from bruce.sysid import params as P


def test_parallel_axis_theorem_for_a_point_mass():
    """A 2 kg point mass at (0.1, 0, 0): h = m c, I_o = m (|c|^2 1 - c c^T) about the frame origin."""
    p = P.link_to_params(LinkInertia(2.0, np.array([0.1, 0.0, 0.0]), np.zeros((3, 3))))
    np.testing.assert_allclose(p, [2.0, 0.2, 0.0, 0.0, 0.0, 0.0, 0.02, 0.0, 0.0, 0.02], atol=1e-15)
    np.testing.assert_allclose(P.inertia_origin(p), np.diag([0.0, 0.02, 0.02]), atol=1e-15)
    assert P.is_consistent(p)   # semidefinite: a point mass is the boundary of consistency


def test_order_is_pinocchios_dynamic_parameters():
    li = LinkInertia(0.7, np.array([0.01, -0.02, 0.03]),
                     np.array([[3e-4, 1e-5, -2e-5], [1e-5, 4e-4, 3e-5], [-2e-5, 3e-5, 5e-4]]))
    ref = pin.Inertia(li.mass, li.com, li.inertia).toDynamicParameters()
    np.testing.assert_allclose(P.link_to_params(li), ref, rtol=1e-12, atol=1e-18)


def test_body_names_follow_the_pinocchio_joint_order(robot):
    m = build_model(robot)
    assert len(P.BODY_NAMES) == 11 and P.BODY_NAMES[0] == "body"
    assert list(P.BODY_NAMES[1:]) == [m.names[i] for i in range(2, m.njoints)]
    assert list(P.robot_bodies(robot)) == list(P.BODY_NAMES)
    assert P.robot_params(robot).shape == (P.N_PARAMS * 11,)


def test_zero_mass_gives_a_zero_body_and_is_not_consistent():
    li = P.params_to_link(np.zeros(10))
    assert li.mass == 0.0 and not li.com.any() and not li.inertia.any()
    assert not P.is_consistent(np.zeros(10))


def test_pseudo_inertia_of_a_box_is_its_second_moment():
    """Uniform box of mass m, sides (a, b, c) centred at the origin: S = diag(m a^2, m b^2, m c^2) / 12."""
    m, a, b, c = 3.0, 0.2, 0.1, 0.4
    I = m / 12 * np.diag([b * b + c * c, a * a + c * c, a * a + b * b])
    J = P.pseudo_inertia(P.link_to_params(LinkInertia(m, np.zeros(3), I)))
    np.testing.assert_allclose(J[:3, :3], m / 12 * np.diag([a * a, b * b, c * c]), atol=1e-15)
    assert J[3, 3] == m and not J[:3, 3].any()
    assert np.linalg.eigvalsh(J).min() > 0


def test_skew_is_the_cross_product():
    v, w = np.array([1.0, -2.0, 0.5]), np.array([0.3, 0.4, -1.0])
    np.testing.assert_allclose(P.skew(v) @ w, np.cross(v, w))
    assert P.is_consistent(P.link_to_params(LinkInertia(1.0, np.zeros(3), np.diag([1.0, 1.0, 1.9]))))
    assert not P.is_consistent(P.link_to_params(LinkInertia(1.0, np.zeros(3), np.diag([1.0, 1.0, 2.1]))))
    assert P.is_consistent(P.link_to_params(LinkInertia(1.0, np.zeros(3), np.diag([1.0, 1.0, 2.1]))), tol=0.1)
