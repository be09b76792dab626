"""Closed loop in MuJoCo: the WBC keeps BRUCE standing; contact forces carry the weight inside the pyramids."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.control.rotations import log3
from tests.mj_harness import Loop


@pytest.fixture(scope="module")
def standing(robot):
    loop = Loop(robot)
    return loop, loop.run(10.0)


def test_stands_ten_seconds(standing):
    loop, log = standing
    z = log["p_true"][:, 2]
    assert z.min() > z[0] - 0.03, "base sank"
    tilt = np.degrees([np.linalg.norm(log3(R)) for R in log["R_true"]])
    assert tilt.max() < 3.0
    assert np.all(log["ok"][10:]), "solver failures while standing"
    assert not np.any(log["fallback"])
    # all four contact points stay loaded
    fz = log["f_mj"][:, :, 2]
    assert np.all(fz[250:] > 1.0)


def test_contact_forces_sum_to_weight(standing):
    loop, log = standing
    W = loop.wbc.dyn.weight
    after = log["t"] > 0.5
    fz_mj = log["f_mj"][after, :, 2].sum(axis=1)
    fz_qp = log["f_qp"][after, :, 2].sum(axis=1)
    assert np.max(np.abs(fz_mj - W)) / W < 0.02
    assert np.max(np.abs(fz_qp - W)) / W < 0.02


def test_forces_inside_friction_pyramids(standing):
    loop, log = standing
    mu = loop.wbc.params.mu
    after = log["t"] > 0.5
    for f in (log["f_qp"][after], log["f_mj"][after]):
        fz = f[..., 2]
        assert np.all(fz >= -1e-6)
        assert np.all(np.abs(f[..., 0]) <= mu * fz + 1e-3)
        assert np.all(np.abs(f[..., 1]) <= mu * fz + 1e-3)


def test_estimator_vs_truth_while_standing(standing):
    loop, log = standing
    ori = np.degrees([np.linalg.norm(log3(a.T @ b)) for a, b in zip(log["R_true"], log["R_est"])])
    dv = log["v_true"] - log["v_est"]
    assert ori.max() <= 1.0
    assert np.sqrt(np.mean(np.sum(dv ** 2, axis=1))) <= 0.05
