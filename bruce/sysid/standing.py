"""Floating-base variant: the robot standing on both feet, its torso swaying through leg IK, no force sensing.

Motion: the torso pose relative to the start follows a sum of sinusoids per axis (x, y, z [m]; roll, pitch, yaw
[rad], ``config/sysid.toml`` ``[standing]``); the feet stay where they are (leg IK of :mod:`bruce.model.ik` for the
mid-foot points, foot flat and forward), joint PD tracks the IK angles (no feed-forward: the contact-force split is
unknown). A second motion with other frequencies is the held-out segment.

Identification without contact forces (Mistry, Schaal & Yamane's projection): with both feet fixed,
``M(q) a + h = S^T tau + J_c^T f`` and ``N^T J_c^T = 0`` for an orthonormal basis ``N`` of the null space of the
feet's 12 x 16 Jacobian ``J_c`` (6-D frames ``ankle_r``, ``ankle_l``), so ``N^T Y(q, v, a) pi = N^T (S^T tau -
armature a)``: 4 rows per sample, with the base rows included, so the torso and the total mass are identifiable.

Record keys (in addition to :mod:`bruce.sysid.run`'s ``t, q, dq, tau, tau_cmd, segment, dt_record, ...``):
``q_base`` (N x 7, pinocchio ``[p_wb, quat x y z w]``), ``v_base`` (N x 6, pinocchio LOCAL ``[v_b; w_b]``),
``mode = "standing"``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bruce.config import RobotConfig, require_keys
from bruce.enums import LEGS
from bruce.errors import UserError
from bruce.model.mjcf import build_mujoco_model
from bruce.model.structure import all_joints
from bruce.sysid.params import robot_params


@dataclass(frozen=True)
class StandSettings:
    """``[standing]`` of ``config/sysid.toml``: per torso axis (x, y, z, roll, pitch, yaw) amplitudes and
    frequencies of the excitation and validation motions, PD gains per leg joint, durations."""

    amplitude: np.ndarray
    freq_excitation: np.ndarray
    freq_validation: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    excitation_s: float
    validation_s: float
    settle_s: float
    ramp_s: float
    record_decimation: int

    KEYS = ("amplitude", "freq_excitation_hz", "freq_validation_hz", "kp", "kd", "excitation_s", "validation_s",
            "settle_s", "ramp_s", "record_decimation")

    @classmethod
    def from_dict(cls, d: dict) -> "StandSettings":
        """Every key of the table required (:func:`bruce.config.require_keys`)."""
        d = require_keys(d, cls.KEYS, "sysid.toml [standing]")
        a = lambda k: np.asarray(d[k], float)  # noqa: E731
        return cls(a("amplitude"), a("freq_excitation_hz"), a("freq_validation_hz"), a("kp"), a("kd"),
                   float(d["excitation_s"]), float(d["validation_s"]), float(d["settle_s"]), float(d["ramp_s"]),
                   int(d["record_decimation"]))


def _rpy(a: np.ndarray) -> np.ndarray:
    """Rotation R = Rz(yaw) Ry(pitch) Rx(roll) from ``[roll, pitch, yaw]``."""
    cr, sr, cp, sp, cy, sy = np.cos(a[0]), np.sin(a[0]), np.cos(a[1]), np.sin(a[1]), np.cos(a[2]), np.sin(a[2])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def torso_offsets(s: StandSettings, t: np.ndarray, freq: np.ndarray) -> np.ndarray:
    """Torso pose offsets (len(t) x 6) at ``t`` [s]: ``A sin(2 pi f t)`` faded in over the first and out over the
    last ``ramp_s`` of ``t`` (smoothstep), so consecutive motions join smoothly at rest."""
    w = np.clip(np.minimum(t - t[0], t[-1] - t) / s.ramp_s, 0, 1)
    fade = w * w * w * (10 - 15 * w + 6 * w * w)
    return fade[:, None] * s.amplitude * np.sin(2 * np.pi * np.outer(t, freq))


def joint_targets(robot: RobotConfig, offsets: np.ndarray) -> np.ndarray:
    """Leg DH angles (len x 10) keeping both mid-feet at their stand-pose positions while the torso moves."""
    from bruce.model.ik import LegIK
    from bruce.model.kinematics import fk

    mid = {leg: fk(robot, leg, robot.joints.stand)["mid"] for leg in LEGS}
    iks = {leg: LegIK(robot, leg) for leg in LEGS}
    out = np.empty((len(offsets), 10))
    ex = np.array([1.0, 0.0, 0.0])
    for k, o in enumerate(offsets):
        R = _rpy(o[3:])
        for i, leg in enumerate(LEGS):
            out[k, 5 * i:5 * i + 5] = iks[leg].solve(R.T @ (mid[leg] - o[:3]), R.T @ ex)
    return out


def simulate_standing(true_robot: RobotConfig, nominal: RobotConfig, s: StandSettings, noise_tau: float = 0.0,
                      noise_seed: int = 0) -> dict[str, np.ndarray]:
    """Stand ``true_robot`` on the floor (MuJoCo, free base), settle, run the excitation then the validation torso
    motion with joint PD on the IK targets (computed with the ``nominal`` kinematics); the record dict."""
    import mujoco

    from bruce.model.kinematics import fk

    m = build_mujoco_model(true_robot)
    d = mujoco.MjData(m)
    dt = float(m.opt.timestep)
    names = [j.name for j in all_joints(true_robot)]
    qadr = np.array([m.joint(n).qposadr[0] for n in names])
    vadr = np.array([m.joint(n).dofadr[0] for n in names])
    aadr = np.array([m.actuator(n).id for n in names])
    n_set, n_exc, n_val = (int(round(x / dt)) for x in (s.settle_s, s.excitation_s, s.validation_s))
    off = np.vstack([np.zeros((n_set, 6)), torso_offsets(s, np.arange(n_exc) * dt, s.freq_excitation),
                     torso_offsets(s, np.arange(n_val) * dt, s.freq_validation)])
    seg = np.r_[np.zeros(n_set, int), np.full(n_exc, 1), np.full(n_val, 2)]
    # the fades at both ends of each motion are not used by the fit
    nr = int(s.ramp_s / dt)
    for start, n in ((n_set, n_exc), (n_set + n_exc, n_val)):
        seg[start:start + nr] = 0
        seg[start + n - nr:start + n] = 0
    th = joint_targets(nominal, off)
    dth = np.gradient(th, dt, axis=0)
    stand = np.tile(nominal.joints.stand, 2)
    d.qpos[2] = -fk(nominal, "r", nominal.joints.stand)["mid"][2] + 0.002
    d.qpos[3:7] = [1.0, 0.0, 0.0, 0.0]
    d.qpos[qadr] = stand
    mujoco.mj_forward(m, d)
    kp, kd = np.tile(s.kp, 2), np.tile(s.kd, 2)
    tmax = true_robot.actuators.torque_max
    dec = max(1, s.record_decimation)
    idx = np.arange(0, len(seg), dec)
    rec = {k: np.empty((len(idx), w)) for k, w in (("q", 10), ("dq", 10), ("tau_cmd", 10), ("q_base", 7),
                                                   ("v_base", 6))}
    R = np.zeros(9)
    r = 0
    for k in range(len(seg)):
        u = np.clip(kp * (th[k] - d.qpos[qadr]) + kd * (dth[k] - d.qvel[vadr]), -tmax, tmax)
        d.ctrl[aadr] = u
        if k % dec == 0:
            quat = d.qpos[3:7]
            mujoco.mju_quat2Mat(R, quat)
            rec["q"][r], rec["dq"][r], rec["tau_cmd"][r] = d.qpos[qadr], d.qvel[vadr], u
            rec["q_base"][r] = np.r_[d.qpos[:3], quat[1:], quat[0]]
            rec["v_base"][r] = np.r_[R.reshape(3, 3).T @ d.qvel[:3], d.qvel[3:6]]
            r += 1
        mujoco.mj_step(m, d)
    z = rec["q_base"][:, 2]
    if z.min() < z[0] - 0.05:
        from bruce.errors import UserError

        k = int(np.argmax(z < z[0] - 0.05))
        raise UserError(f"the standing robot fell at t = {idx[k] * dt:.2f} s (torso dropped 5 cm); reduce "
                        "[standing] amplitude in config/sysid.toml")
    rng = np.random.default_rng(noise_seed)
    rec["tau"] = rec["tau_cmd"] + (rng.normal(scale=noise_tau, size=rec["tau_cmd"].shape) if noise_tau > 0 else 0)
    rec["t"] = idx * dt
    rec["segment"] = seg[idx]
    rec["q_des"] = th[idx]
    rec["dt_record"] = np.array(dt * dec)
    rec["noise_tau"] = np.array(noise_tau)
    rec["true_params"] = robot_params(true_robot)
    rec["nominal_params"] = robot_params(nominal)
    rec["mode"] = np.array("standing")
    return rec


@dataclass
class StandSignals:
    """Conditioned standing samples: pinocchio ``q`` (N x 17), ``v``, ``a`` (N x 16), joint ``tau`` (N x 10)."""

    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray


def condition_standing(rec: dict, sample_hz: float, cutoff_hz: float, order: int, segment: int) -> StandSignals:
    from scipy.signal import butter, filtfilt


    dt = float(rec["dt_record"])
    v = np.hstack([np.asarray(rec["v_base"], float), np.asarray(rec["dq"], float)])
    a = np.gradient(v, dt, axis=0)
    tau = np.asarray(rec["tau"], float)
    nyq = 0.5 / dt
    if 0 < cutoff_hz < nyq:
        b, aa = butter(order, cutoff_hz / nyq)
        v, a, tau = (filtfilt(b, aa, x, axis=0) for x in (v, a, tau))
    idx = np.flatnonzero(np.asarray(rec["segment"]) == segment)
    if len(idx) == 0:
        raise UserError(f"record has no samples of segment {segment}")
    idx = idx[::max(1, int(round(1.0 / (sample_hz * dt))))]
    q = np.hstack([np.asarray(rec["q_base"], float), np.asarray(rec["q"], float)])
    return StandSignals(q[idx], v[idx], a[idx], tau[idx])


def projected_rows(robot: RobotConfig, sig: StandSignals) -> tuple[np.ndarray, np.ndarray]:
    """``(N^T Y, N^T (S^T tau - armature a))`` stacked over the samples (4 rows each for two flat feet)."""
    import pinocchio as pin

    from bruce.model.pin_model import build_model

    model = build_model(robot)
    data = model.createData()
    frames = [model.getFrameId(f"ankle_{leg}") for leg in LEGS]
    rows, rhs = [], []
    for q, v, a, tau in zip(sig.q, sig.v, sig.a, sig.tau):
        Y = np.array(pin.computeJointTorqueRegressor(model, data, q, v, a))
        pin.computeJointJacobians(model, data, q)
        J = np.vstack([pin.getFrameJacobian(model, data, f, pin.LOCAL) for f in frames])
        _, sv, Vt = np.linalg.svd(J)
        N = Vt[int(np.sum(sv > 1e-9 * sv[0])):].T
        rows.append(N.T @ Y)
        rhs.append(N.T @ (np.r_[np.zeros(6), tau] - model.armature * a))
    return np.vstack(rows), np.concatenate(rhs)
