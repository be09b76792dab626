"""bruce.sysid.fit on synthetic (pinocchio) data, and the simulated robot hung by the torso (MuJoCo)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bruce.sysid.excitation import random_trajectory
from bruce.sysid.fit import FitResult, Signals, identifiable_error, identify, torque_rms
from bruce.sysid.params import BODY_NAMES, N_PARAMS, link_to_params, params_to_link, pseudo_inertia, robot_params
from bruce.sysid.perturb import perturb_robot
from bruce.sysid.regressor import FixedBaseRegressor
from bruce.sysid.settings import load_sysid_settings


def _signals(robot, truth, seed, n=120):
    tr = random_trajectory(robot, dataclasses.replace(load_sysid_settings().excitation, f0=0.5), seed=seed, f0=0.5)
    q, dq, ddq = tr.evaluate(np.linspace(0, tr.period, n, endpoint=False))
    tau = FixedBaseRegressor.from_robot(robot).torques(robot_params(truth), q, dq, ddq)
    return Signals(q, dq, ddq, tau)


def _assert_consistent(res: FitResult):
    for b in res.bodies:
        p = res.params[BODY_NAMES.index(b) * N_PARAMS:][:N_PARAMS]
        assert p[0] > 0, b
        assert np.linalg.eigvalsh(pseudo_inertia(p))[0] > 0, b


@pytest.fixture(scope="module")
def synthetic(robot):
    truth = perturb_robot(robot, 11)
    return truth, _signals(robot, truth, 1), _signals(robot, truth, 2)


def test_fit_recovers_identifiable_dynamics(robot, synthetic):
    truth, fit_sig, val_sig = synthetic
    res = identify(robot, fit_sig, dataclasses.replace(load_sysid_settings().fit, reg_weight=1e-8))
    _assert_consistent(res)
    rms_nom = torque_rms(robot, res.nominal, val_sig)
    rms_id = torque_rms(robot, res.params, val_sig)
    assert rms_id < rms_nom / 20
    err, err_nom = identifiable_error(robot, res, robot_params(truth))
    assert err < 0.1 * err_nom
    # parameters the joint torques never see (hung torso, massless hip roll) stay nominal
    for b in ("body", "hip_roll_r", "hip_roll_l"):
        i = BODY_NAMES.index(b) * N_PARAMS
        assert np.array_equal(res.params[i:i + N_PARAMS], res.nominal[i:i + N_PARAMS])


def test_hanger_wrench_identifies_total_mass(robot, synthetic):
    truth, fit_sig, val_sig = synthetic
    reg = FixedBaseRegressor.from_robot(robot)
    pi_t = robot_params(truth)
    rows = reg.stack(fit_sig.q, fit_sig.dq, fit_sig.ddq, wrench=True) @ pi_t
    wrench = rows.reshape(-1, 16)[:, :6]
    sig = Signals(fit_sig.q, fit_sig.dq, fit_sig.ddq, fit_sig.tau, wrench)
    res = identify(robot, sig, dataclasses.replace(load_sysid_settings().fit, reg_weight=1e-8))
    assert "body" in res.bodies
    _assert_consistent(res)
    m_id = sum(res.params[BODY_NAMES.index(b) * N_PARAMS] for b in res.bodies)
    assert m_id == pytest.approx(truth.mass_total, rel=1e-4)
    assert abs(robot.mass_total - truth.mass_total) / truth.mass_total > 0.01  # the nominal total was off
    assert torque_rms(robot, res.params, val_sig) < torque_rms(robot, res.nominal, val_sig) / 20


def test_joint_friction_and_armature(robot, synthetic):
    from bruce.sysid.fit import joint_columns

    truth, fit_sig, val_sig = synthetic
    rng = np.random.default_rng(0)
    theta = np.r_[np.tile(robot.actuators.joint_armature, 2) * rng.uniform(0.8, 1.2, 10),
                  rng.uniform(0.005, 0.03, 10), rng.uniform(0.005, 0.03, 10)]
    reg = FixedBaseRegressor.from_robot(robot)

    def with_friction(sig):
        tau = sig.tau - sig.ddq * reg.armature + (joint_columns(sig.dq, sig.ddq) @ theta).reshape(-1, 10)
        return Signals(sig.q, sig.dq, sig.ddq, tau)

    fit_f, val_f = with_friction(fit_sig), with_friction(val_sig)
    res = identify(robot, fit_f, dataclasses.replace(load_sysid_settings().fit, reg_weight=1e-8, joint_params=True))
    _assert_consistent(res)
    assert res.joint is not None and np.all(res.joint >= 0)
    assert np.allclose(res.joint[10:], theta[10:], rtol=0.05, atol=5e-4)  # viscous and Coulomb
    assert torque_rms(robot, res.params, val_f, res.joint) < torque_rms(robot, res.nominal, val_f) / 20
    # without the joint model the same data are explained much worse
    plain = identify(robot, fit_f, dataclasses.replace(load_sysid_settings().fit, reg_weight=1e-8))
    assert torque_rms(robot, plain.params, val_f) > 5 * torque_rms(robot, res.params, val_f, res.joint)


def test_strong_regularization_stays_nominal(robot, synthetic):
    _, fit_sig, _ = synthetic
    res = identify(robot, fit_sig, dataclasses.replace(load_sysid_settings().fit, reg_weight=1e3))
    _assert_consistent(res)
    assert np.allclose(res.params, res.nominal, rtol=1e-3, atol=1e-7)


def test_nominal_data_gives_nominal_dynamics(robot):
    sig = _signals(robot, robot, 4, n=60)
    res = identify(robot, sig, dataclasses.replace(load_sysid_settings().fit, reg_weight=1e-8))
    assert res.report["divergence"] < 1e-3
    assert torque_rms(robot, res.params, sig) < 1e-4


def test_hung_mujoco_model_matches_regressor(robot):
    """The hung MuJoCo model of a perturbed robot has the joint torques the regressor predicts for its parameters,
    and moving a point mass across the knee axis changes no MuJoCo joint torque either."""
    import dataclasses

    import mujoco

    from bruce.model.structure import all_joints
    from bruce.sysid.run import hung_mjcf

    truth = perturb_robot(robot, 3)
    knee, thigh = truth.links["knee_r"], truth.links["hip_pitch_r"]
    pm = np.array([0.01, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0])  # 10 g at the knee frame origin (on the knee axis)
    pm_thigh = link_to_params(dataclasses.replace(knee, mass=0.01, com=np.array([robot.kin.a3, 0, 0]),
                                                  inertia=np.zeros((3, 3))))
    moved = dataclasses.replace(truth, links={**truth.links,
                                              "knee_r": params_to_link(link_to_params(knee) - pm),
                                              "hip_pitch_r": params_to_link(link_to_params(thigh) + pm_thigh)})
    reg = FixedBaseRegressor.from_robot(robot)
    rng = np.random.default_rng(0)
    q = robot.joints.stand[None, :].repeat(2, 0).ravel() + rng.normal(scale=0.2, size=10)
    dq, ddq = rng.normal(size=10), rng.normal(scale=5, size=10)
    out = []
    for r in (truth, moved):
        m = mujoco.MjModel.from_xml_string(hung_mjcf(r, 0.6))
        d = mujoco.MjData(m)
        names = [j.name for j in all_joints(r)]
        qa = [m.joint(n).qposadr[0] for n in names]
        va = [m.joint(n).dofadr[0] for n in names]
        assert m.nq == 10  # no free joint: the torso is welded
        d.qpos[qa], d.qvel[va], d.qacc[va] = q, dq, ddq
        mujoco.mj_inverse(m, d)
        out.append(d.qfrc_inverse[va].copy())
        # the hanger load cell reads the free-flyer rows of the regressor (forward dynamics under these torques)
        d.ctrl[[m.actuator(n).id for n in names]] = out[-1]
        mujoco.mj_forward(m, d)
        assert np.allclose(d.qacc[va], ddq, atol=1e-8)
        w = np.r_[d.sensor("hang_force").data, d.sensor("hang_torque").data]
        Yw = reg.rows(q, dq, ddq, wrench=True)[:6]
        assert np.allclose(w, Yw @ robot_params(r), atol=1e-8)
    pred = reg.torques(robot_params(truth), q[None], dq[None], ddq[None])[0]
    assert np.allclose(out[0], pred, atol=1e-10)
    assert np.allclose(out[1], out[0], atol=1e-12)
    assert abs(moved.links["knee_r"].mass - knee.mass) > 0.009
