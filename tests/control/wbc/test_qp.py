"""bruce.control.wbc.qp: the whole-body QP's fixed layout on OSQP (friction pyramid, swing contacts, mu updates).

(A rejected update and non-finite data being caught is asserted by
tests/control/wbc/test_controller.py::test_qp_detects_a_rejected_update.)"""

from __future__ import annotations

import numpy as np
import pytest

from bruce.control.wbc.params import load_wbc_params
from bruce.control.wbc.qp import N_DYN, NC, NQDD, NX, WbcQP


@pytest.fixture(scope="module")
def params():
    return load_wbc_params()


def _force_qp(p, mu, target, fz_max=(100.0, 100.0, 100.0, 100.0)):
    """min |x - x*|^2 with qdd[:6] = 0 (dynamics rows), contact j's forces pulled toward ``target[j]`` (world)."""
    qp = WbcQP(mu, p.osqp, p.residual_check)
    qp.P[:] = np.eye(NX)
    qp.q[NQDD:] = -np.asarray(target, float).ravel()
    qp.A[:N_DYN, :N_DYN] = np.eye(N_DYN)
    qp.l[:N_DYN] = qp.u[:N_DYN] = 0.0
    for j in range(4):
        qp.u[N_DYN + 5 * j + 4] = fz_max[j]
    return qp


def test_layout_sizes():
    assert (NQDD, NX, NC) == (16, 28, 26)


def test_friction_pyramid_projects_a_force_outside_the_cone(params):
    # toe_r asked for (10, 0, 5) N with mu 0.5: the nearest point with fx <= mu fz is (4, 0, 8)
    target = np.zeros((4, 3))
    target[0] = (10.0, 0.0, 5.0)
    target[1:] = (0.0, 0.0, 20.0)
    qp = _force_qp(params, 0.5, target)
    res = qp.solve()
    assert res.ok, res.status
    f = qp.x[NQDD:].reshape(4, 3)
    np.testing.assert_allclose(f[0], [4.0, 0.0, 8.0], atol=2e-2)
    np.testing.assert_allclose(f[1:], target[1:], atol=2e-2)           # inside the cone: untouched
    np.testing.assert_allclose(qp.x[:N_DYN], 0.0, atol=1e-3)           # the dynamics equalities hold


def test_swing_contact_bounds_zero_every_force_component(params):
    target = np.tile([3.0, -2.0, 30.0], (4, 1))
    qp = _force_qp(params, 0.5, target, fz_max=(100.0, 100.0, 0.0, 0.0))   # left foot swings
    assert qp.solve().ok
    f = qp.x[NQDD:].reshape(4, 3)
    np.testing.assert_allclose(f[2:], 0.0, atol=1e-3)                  # fz in [0, 0] and the pyramid zeroes fx, fy
    np.testing.assert_allclose(f[:2], target[:2], rtol=3e-3, atol=2e-2)


def test_set_mu_rewrites_the_friction_rows_for_the_next_solve(params):
    target = np.zeros((4, 3))
    target[:, :] = (10.0, 0.0, 5.0)
    qp = _force_qp(params, 0.5, target)
    qp.set_mu(1.0)
    assert qp.mu == 1.0
    rows = qp.A[N_DYN:N_DYN + 5, NQDD + 2]
    np.testing.assert_array_equal(rows, [-1.0, 1.0, -1.0, 1.0, 1.0])
    assert qp.solve().ok
    f = qp.x[NQDD:].reshape(4, 3)
    # fx <= fz with (10, 0, 5): violation 5 over |(1, 0, -1)|^2 = 2 -> (7.5, 0, 7.5)
    np.testing.assert_allclose(f[0], [7.5, 0.0, 7.5], atol=2e-2)
    assert qp.solves == 1 and qp.failures == 0 and qp.rejected_updates == 0


def test_l_above_u_is_refused_before_osqp_sees_it(params):
    qp = _force_qp(params, 0.5, np.zeros((4, 3)))
    assert qp.solve().ok
    x_ok = qp.x.copy()
    qp.l[0], qp.u[0] = 1.0, 0.0
    res = qp.solve()
    assert not res.ok and res.status_val == -1 and "l > u" in res.status
    assert qp.failures == 1 and qp.rejected_updates == 1
    np.testing.assert_array_equal(qp.x, x_ok)                          # the last good solution is kept
