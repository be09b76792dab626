"""BRUCE's gains with a stance foot as the passive contact (pinocchio), the GainMonitor, and the CLI."""

from __future__ import annotations

import json

import numpy as np
import pinocchio as pin
import pytest

from bruce.analysis import gains as Gm
from bruce.analysis.bruce_gains import BruceGains, configuration, named_poses
from bruce.analysis.monitor import GainMonitor

RNG = np.random.default_rng(3)


def _random_q(robot) -> np.ndarray:
    lo = np.tile(robot.joints.lower, 2)
    hi = np.tile(robot.joints.upper, 2)
    th = lo + (0.2 + 0.6 * RNG.random(10)) * (hi - lo)
    quat = pin.Quaternion(pin.utils.rpyToMatrix(*(0.2 * RNG.normal(size=3)))).coeffs()
    return configuration(th, quat, RNG.normal(size=3))


@pytest.fixture(scope="module")
def bg(robot):
    return BruceGains(robot)


@pytest.mark.parametrize("leg", ["r", "l"])
def test_velocity_gain_is_a_physical_velocity_step(bg, robot, leg):
    """Apply the velocity step the gain assumes (joint rates dtheta, the passive foot reacting with no impulse,
    the contact point still) to the full floating-base model: pinocchio's centroidal momentum must have zero
    angular momentum about the contact point and COM velocity G_va dtheta."""
    q = _random_q(robot)
    bg.compute(q, (leg,))
    H, c = bg.augmented(leg)
    dth = RNG.normal(size=10)
    w_f = -np.linalg.solve(H[3:6, 3:6], H[3:6, 6:] @ dth)
    v = bg.T @ np.concatenate([np.zeros(3), w_f, dth])
    model, data = bg.model, bg.data
    pin.forwardKinematics(model, data, q, v)
    fid = bg.frame_ids[leg]
    twist = pin.getFrameVelocity(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
    np.testing.assert_allclose(twist.linear, 0.0, atol=1e-12)
    np.testing.assert_allclose(twist.angular, w_f, atol=1e-12)
    hg = pin.computeCentroidalMomentum(model, data, q, v)
    l, k_G = hg.linear, hg.angular
    c_now = data.com[0] - data.oMf[fid].translation
    np.testing.assert_allclose(c_now, c, atol=1e-12)
    k_contact = k_G + np.cross(c, l)
    assert np.abs(k_contact).max() < 1e-10 * max(1.0, np.abs(l).max())
    lg = bg.legs[leg]
    np.testing.assert_allclose(lg.G[0] @ dth, l[:2] / bg.mass, rtol=1e-9, atol=1e-12)
    # the reference implementation agrees with the numba kernel
    ref = Gm.horizontal_gains(Gm.gain_basis(H, c, bg.mass))
    for i, name in enumerate(Gm.GAIN_NAMES):
        np.testing.assert_allclose(lg.G[i], ref[name], rtol=1e-8, atol=1e-12)
    assert lg.norms[0, 0, 1] == pytest.approx(np.linalg.norm(ref["va"], 2), rel=1e-10)


def test_base_position_does_not_matter_but_orientation_does(bg, robot):
    th = np.tile(robot.joints.stand, 2)
    a = bg.compute(configuration(th))["r"].norms.copy()
    b = bg.compute(configuration(th, None, np.array([1.0, -2.0, 0.3])))["r"].norms.copy()
    np.testing.assert_allclose(a, b, rtol=1e-10)
    quat = pin.Quaternion(pin.utils.rpyToMatrix(0.3, 0.2, 0.0)).coeffs()
    d = bg.compute(configuration(th, quat))["r"].norms.copy()
    assert not np.allclose(a, d, rtol=1e-3)


def test_named_poses_and_monitor(robot):
    poses = named_poses(robot)
    assert {"stand", "straight", "crouch"} <= set(poses)
    mon = GainMonitor(robot)
    out1 = mon.compute(np.array([0.0, 0.0, 0.0, 1.0]), np.tile(poses["stand"], 2))
    G1 = out1["r"].G
    va_stand = out1["r"].norms[0, 0, 1]
    out2 = mon.compute(np.array([0.0, 0.0, 0.0, 2.0]), np.tile(poses["crouch"], 2))  # unnormalised quat is fine
    assert out2["r"].G is G1  # preallocated, reused
    assert out2["r"].norms[0, 0, 1] != pytest.approx(va_stand, rel=1e-3)
    ref = BruceGains(robot).compute(configuration(poses["crouch"]))
    np.testing.assert_allclose(out2["l"].G, ref["l"].G, rtol=1e-12)
    # a crouch lowers the COM: angular gains up, linear velocity gains down
    assert out2["r"].c[2] < BruceGains(robot).compute(configuration(poses["stand"]))["r"].c[2]


# ------------------------------------------------------------------------------------------ CLI

def test_cli_biped5_json(cli):
    r = cli("gains", "biped5", "--params", "mb=0.6,lb=0.3,mt=0.4,lt=0.5,cb=0.4,ct=0.6,cs=0.3", "--grid", "2", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    keys = [f"{g}_{rw}" for g in ("va", "wa", "ma", "oa") for rw in ("xy", "x", "y")]
    assert all(d[k] > 0 for k in keys)
    assert d["n_poses"] == 128
    for g in ("va", "wa", "ma", "oa"):  # the 2-norm of both rows is at least that of each row
        assert d[f"{g}_xy"] >= max(d[f"{g}_x"], d[f"{g}_y"]) - 1e-12
    r2 = cli("gains", "biped5", "--params", "mb=0.6,lb=0.3,mt=0.4,lt=0.5,cb=0.4,ct=0.6,cs=0.3", "--grid", "2",
             "--norm", "inf", "--wg", "frontal", "--wa", "hips", "--json")
    assert r2.returncode == 0, r2.stderr
    d2 = json.loads(r2.stdout)
    assert d2["wg"] == [9.0, 1.0] and d2["va_xy"] != pytest.approx(d["va_xy"])


@pytest.mark.parametrize("args", [
    ("gains", "biped5", "--params", "mb=0.9,lb=0.3,mt=0.4,lt=0.5,cb=0.4,ct=0.6,cs=0.3"),
    ("gains", "biped5", "--params", "mb=0.6"),
    ("gains", "biped5", "--params", "baseline", "--wa", "1,2"),
    ("gains", "biped5", "--params", "baseline", "--grid", "0"),
    ("gains", "optimize", "--gain", "zz"),
    ("gains", "bruce", "--pose", "moonwalk"),
    ("gains", "bruce", "--q", "1,2,3"),
])
def test_cli_bad_input_is_one_line_exit_2(cli, args):
    r = cli(*args)
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_cli_optimize_and_bruce_and_plot(cli, tmp_path):
    r = cli("gains", "optimize", "--gain", "ma", "--rows", "y", "--grid", "2", "--levels", "2", "--maxiter", "3",
            "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    from bruce.analysis.biped5 import load_biped5

    cfg = load_biped5()
    for k, v in d["params"].items():
        lo, hi = cfg.bounds[k]
        assert lo <= v <= hi
    assert d["objective"] > 0 and "%" in r.stderr  # progress bar on stderr
    r = cli("gains", "bruce", "--pose", "crouch", "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    assert set(d["stance"]) == {"r", "l"}
    assert np.asarray(d["stance"]["r"]["ma"]).shape == (2, 10)
    out = tmp_path / "fig4.png"
    r = cli("gains", "plot", "--params", "baseline", "--out", str(out), "--poses", "3", "--json")
    assert r.returncode == 0, r.stderr
    assert out.stat().st_size > 10_000
    assert json.loads(r.stdout) == {"plot": str(out.resolve()), "poses": 3, "params": "baseline"}
