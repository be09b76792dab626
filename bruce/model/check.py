"""Cross-checks of the robot models built from ``config/robot.toml`` (``bruce model check``).

At ``n`` random states (joint angles uniform within the limits, random base pose and velocity):

- ``fk_pinocchio_m`` / ``fk_mujoco_m``: closed-form whole-body foot points (all 8) vs pinocchio frames and MuJoCo
  sites [m]; ``rotation_pinocchio``: foot orientations vs pinocchio (max abs element);
- ``jacobian_fd``: leg linear/angular Jacobians vs central finite differences of FK, ``jacobian_dot_fd``: their
  time derivatives vs finite differences of the Jacobians along ``thetadot`` (max abs, m or rad per rad);
- ``wholebody_pinocchio``: closed-form whole-body J, J_dot v, J_w, J_w_dot v vs :class:`RobotDynamics` (pinocchio);
- ``H_rel``: mass matrix pinocchio vs MuJoCo in the same coordinates (MuJoCo's free-joint linear velocity is in
  world axes: ``v_mj = T v``, ``T = blkdiag(R_wb, I, I)``, so ``H = T^T M_mj T``), max abs error / max abs entry;
- ``Cv_G_rel``: C(q, v) v + G pinocchio vs MuJoCo's ``qfrc_bias`` in the same coordinates: with ``v_mj = T v``,
  ``Cv_G = T^T (qfrc_bias + M_mj [R_wb (w_bb x v_b); 0])`` (the second term is ``M_mj Tdot v``);
- ``mass``: total mass of pinocchio and MuJoCo vs the config [kg];
- ``ik_roundtrip_rad``: IK of FK for every foot point (knee theta_4 <= 0: the IK branch), max angle error [rad];
- ``actuator_roundtrip``: position, velocity and torque maps composed with their inverses;
- arms (issue 25, whatever ``arms.model`` says; skipped for a robot file without ``[arms]``): the 16-joint models
  (:func:`bruce.model.pin_model.build_full_model`, the MuJoCo model with arms) at random states with random arm
  angles: ``arms_fk_pinocchio_m``/``arms_fk_mujoco_m`` closed-form arm joint frames
  (:func:`bruce.model.arms.arm_frames`) vs pinocchio and MuJoCo (position [m] and rotation entries),
  ``arms_H_rel``/``arms_Cv_G_rel`` pinocchio vs MuJoCo as above (22 DoF), ``arms_mass_kg`` both totals vs the
  config; ``arms_lumped_rel``: the full model with the arms locked at ``lumped_at`` vs the lumped model (H, C v + G,
  CoM; max abs error / max abs entry): the torso correction keeps the real robot's mass, COM and inertia;
- ``stand``: the configured ``joints.stand`` (within limits; CoM over the mid-feet and at the gait's
  ``com_height`` above the soles, feet flat: reported with tolerances, see :mod:`bruce.model.stand`).

:func:`run_check` returns ``{"ok": bool, "checks": {name: {"value", "tol", "ok"}}, ...}``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bruce.config import RobotConfig
from bruce.model.arms import arm_frames, load_arms
from bruce.model.mjcf import build_mujoco_model
from bruce.model.structure import CONTACT_POINTS

TOLERANCES = {
    "fk_pinocchio_m": 1e-9,
    "fk_mujoco_m": 1e-9,
    "rotation_pinocchio": 1e-9,
    "jacobian_fd": 1e-6,
    "jacobian_dot_fd": 1e-6,
    "wholebody_pinocchio": 1e-9,
    "H_rel": 1e-6,
    "Cv_G_rel": 1e-6,
    "mass_kg": 1e-9,
    "ik_roundtrip_rad": 1e-9,
    "actuator_roundtrip": 1e-12,
    "arms_fk_pinocchio_m": 1e-9,
    "arms_fk_mujoco_m": 1e-9,
    "arms_H_rel": 1e-6,
    "arms_Cv_G_rel": 1e-6,
    "arms_mass_kg": 1e-9,
    "arms_lumped_rel": 1e-9,
    "stand_com_offset_m": 0.005,
    "stand_com_height_m": 0.005,
    "stand_foot_tilt_rad": 1e-3,
}


def _random_theta(robot: RobotConfig, rng: np.random.Generator, knee_nonpositive: bool = False) -> np.ndarray:
    from bruce.model.limits import LegLimits

    L = LegLimits.from_robot(robot)
    th = rng.uniform(L.lower, L.upper)
    if knee_nonpositive:
        th[3] = rng.uniform(L.lower[3], min(0.0, L.upper[3]))
    lo, hi = L.ankle_range(th[3])
    th[4] = rng.uniform(lo, hi)
    return th


def _free_T(R_wb: np.ndarray, nv: int) -> np.ndarray:
    T = np.eye(nv)
    T[:3, :3] = R_wb
    return T


def arm_errors(robot: RobotConfig, n: int, rng: np.random.Generator) -> dict[str, float]:
    """The ``arms_*`` figures of :func:`run_check` (see the module docstring) at ``n`` random states."""
    import dataclasses

    import mujoco
    import pinocchio as pin

    from bruce.model.pin_model import (
        NQ,
        build_full_model,
        build_model,
        locked_arms_model,
    )

    arms = load_arms(robot)
    full = build_full_model(robot)
    fd = full.createData()
    lumped = build_model(dataclasses.replace(robot, arms={**robot.arms, "model": "lumped"}))
    locked = locked_arms_model(robot, arms.lumped_at)
    ld, kd = lumped.createData(), locked.createData()
    mm = build_mujoco_model(robot, arms=True)
    md = mujoco.MjData(mm)
    M = np.zeros((mm.nv, mm.nv))
    jids = [full.getJointId(js.name) for js in arms.joints]
    bids = [mujoco.mj_name2id(mm, mujoco.mjtObj.mjOBJ_BODY, js.name) for js in arms.joints]
    err: dict[str, float] = dict.fromkeys(
        ("arms_fk_pinocchio_m", "arms_fk_mujoco_m", "arms_H_rel", "arms_Cv_G_rel", "arms_lumped_rel"), 0.0)
    for _ in range(n):
        th = np.r_[_random_theta(robot, rng), _random_theta(robot, rng)]
        qa = rng.uniform(arms.lower, arms.upper)
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        p_wb = rng.normal(scale=0.5, size=3)
        q = np.r_[p_wb, quat[1:], quat[0], th, qa]           # pinocchio: quaternion x, y, z, w
        v = rng.normal(size=full.nv)
        pin.forwardKinematics(full, fd, q)
        H = pin.crba(full, fd, q)
        H = np.triu(H) + np.triu(H, 1).T
        nle = pin.nle(full, fd, q, v)
        R_wb = fd.oMi[1].rotation
        md.qpos[:] = np.r_[p_wb, quat, th, qa]
        md.qvel[:3] = R_wb @ v[:3]
        md.qvel[3:] = v[3:]
        mujoco.mj_forward(mm, md)
        mujoco.mj_fullM(mm, md, M)
        for k, (R, p) in enumerate(arm_frames(arms, qa)):
            Rw, pw = R_wb @ R, p_wb + R_wb @ p
            o = fd.oMi[jids[k]]
            err["arms_fk_pinocchio_m"] = max(err["arms_fk_pinocchio_m"], np.abs(o.translation - pw).max(),
                                             np.abs(o.rotation - Rw).max())
            err["arms_fk_mujoco_m"] = max(err["arms_fk_mujoco_m"], np.abs(md.xpos[bids[k]] - pw).max(),
                                          np.abs(md.xmat[bids[k]].reshape(3, 3) - Rw).max())
        T = _free_T(R_wb, full.nv)
        err["arms_H_rel"] = max(err["arms_H_rel"], np.abs(T.T @ M @ T - H).max() / np.abs(H).max())
        tdv = np.zeros(full.nv)
        tdv[:3] = R_wb @ np.cross(v[3:6], v[:3])
        bias = T.T @ (md.qfrc_bias + M @ tdv)
        err["arms_Cv_G_rel"] = max(err["arms_Cv_G_rel"], np.abs(bias - nle).max() / np.abs(nle).max())
        # locked at lumped_at vs lumped: the same rigid-body system
        ql, vl = q[:NQ], v[:16]
        for a, b in ((pin.crba(lumped, ld, ql), pin.crba(locked, kd, ql)),
                     (pin.nle(lumped, ld, ql, vl), pin.nle(locked, kd, ql, vl)),
                     (pin.centerOfMass(lumped, ld, ql), pin.centerOfMass(locked, kd, ql))):
            err["arms_lumped_rel"] = max(err["arms_lumped_rel"], np.abs(a - b).max() / np.abs(a).max())
    err["arms_mass_kg"] = max(abs(pin.computeTotalMass(full) - robot.mass_total),
                              abs(mm.body_mass.sum() - robot.mass_total))
    return err


def run_check(robot: RobotConfig, n: int = 100, seed: int = 0, com_height: float | None = None) -> dict[str, Any]:
    """Every check of ``bruce model check``; ``com_height`` [m]: the walking gait's CoM height the stand pose is held
    to (``config/gait.toml``, read by the caller: the model layer does not parse gaits; None: not checked)."""
    import mujoco

    from bruce.model import actuator as act
    from bruce.model.dynamics import RobotDynamics, q_from_mujoco
    from bruce.model.ik import LegIK
    from bruce.model.kinematics import (
        FOOT_POINTS,
        kin_params,
        leg_fk,
        leg_fk_jac,
        leg_fk_jac_dot,
    )
    from bruce.model.limits import LegLimits
    from bruce.model.stand import stand_metrics
    from bruce.model.wholebody import WholeBodyKinematics

    rng = np.random.default_rng(seed)
    kin = kin_params(robot)
    dyn = RobotDynamics(robot)
    pm, pd = dyn.model, dyn.data
    mm = build_mujoco_model(robot, arms=False)   # the controllers' 16-DoF system (arms lumped or locked at hold)
    md = mujoco.MjData(mm)
    wb = WholeBodyKinematics(robot)
    M = np.zeros((mm.nv, mm.nv))
    err = {k: 0.0 for k in TOLERANCES if not k.startswith("stand")}
    pidx = {p: i for i, p in enumerate(FOOT_POINTS)}
    fids = {(k, p): pm.getFrameId(f"{p}_{leg}") for k, leg in enumerate("rl") for p in FOOT_POINTS}
    p = np.zeros((4, 3))
    R = np.zeros((3, 3))
    Jv, Jw, dJv, dJw = np.zeros((4, 3, 5)), np.zeros((3, 5)), np.zeros((4, 3, 5)), np.zeros((3, 5))
    pp, pm_, Rp, Rm = np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((3, 3)), np.zeros((3, 3))
    Jp, Jm, Jwp, Jwm = np.zeros((4, 3, 5)), np.zeros((4, 3, 5)), np.zeros((3, 5)), np.zeros((3, 5))
    eps = 1e-6
    iks = [LegIK(robot, leg, check_limits=False) for leg in "rl"]
    for _ in range(n):
        th = np.r_[_random_theta(robot, rng), _random_theta(robot, rng)]
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        qpos = np.r_[rng.normal(scale=0.5, size=3), quat, th]
        v = rng.normal(size=16)
        q = q_from_mujoco(qpos)
        # MuJoCo
        # pinocchio (through the shared wrapper) and closed form
        dyn.update(q, v)
        md.qpos[:] = qpos
        md.qvel[:3] = dyn.R_wb @ v[:3]
        md.qvel[3:] = v[3:]
        mujoco.mj_forward(mm, md)
        mujoco.mj_fullM(mm, md, M)
        wb.update_q(q, v)
        for k, leg in enumerate("rl"):
            for pt in FOOT_POINTS:
                i = pidx[pt]
                err["fk_pinocchio_m"] = max(err["fk_pinocchio_m"],
                                            np.abs(pd.oMf[fids[(k, pt)]].translation - wb.p[k, i]).max())
                err["fk_mujoco_m"] = max(err["fk_mujoco_m"], np.abs(md.site(f"{pt}_{leg}").xpos - wb.p[k, i]).max())
            err["rotation_pinocchio"] = max(err["rotation_pinocchio"], np.abs(dyn.R_f[k] - wb.R[k]).max())
            wbe = max(np.abs(dyn.J_a[k] - wb.J[k, pidx["ankle"]]).max(),
                      np.abs(dyn.Jdv_a[k] - wb.Jdv[k, pidx["ankle"]]).max(),
                      np.abs(dyn.J_w_f[k] - wb.Jw[k]).max(), np.abs(dyn.Jdw_f[k] - wb.Jdw[k]).max())
            err["wholebody_pinocchio"] = max(err["wholebody_pinocchio"], wbe)
        for c, (pt, leg) in enumerate(CONTACT_POINTS):
            k = "rl".index(leg)
            e = max(np.abs(dyn.J_c[c] - wb.J[k, pidx[pt]]).max(), np.abs(dyn.Jdv_c[c] - wb.Jdv[k, pidx[pt]]).max())
            err["wholebody_pinocchio"] = max(err["wholebody_pinocchio"], e)
        T = np.eye(16)
        T[:3, :3] = dyn.R_wb
        err["H_rel"] = max(err["H_rel"], np.abs(T.T @ M @ T - dyn.H).max() / np.abs(dyn.H).max())
        tdv = np.zeros(16)
        tdv[:3] = dyn.R_wb @ np.cross(v[3:6], v[:3])
        bias = T.T @ (md.qfrc_bias + M @ tdv)
        err["Cv_G_rel"] = max(err["Cv_G_rel"], np.abs(bias - dyn.Cv_G).max() / np.abs(dyn.Cv_G).max())
        # leg Jacobians vs finite differences, and IK round trip
        for k in range(2):
            t0 = np.ascontiguousarray(th[5 * k:5 * k + 5])
            td = np.ascontiguousarray(v[6 + 5 * k:11 + 5 * k])
            leg_fk_jac_dot(t0, td, kin, k, p, R, Jv, Jw, dJv, dJw)
            for j in range(5):
                e = np.zeros(5)
                e[j] = eps
                leg_fk(t0 + e, kin, k, pp, Rp)
                leg_fk(t0 - e, kin, k, pm_, Rm)
                fd = (pp - pm_) / (2 * eps)
                W = (Rp - Rm) / (2 * eps) @ R.T
                wfd = np.array([W[2, 1], W[0, 2], W[1, 0]])
                err["jacobian_fd"] = max(err["jacobian_fd"], np.abs(fd - Jv[:, :, j]).max(),
                                         np.abs(wfd - Jw[:, j]).max())
            leg_fk_jac(t0 + eps * td, kin, k, pp, Rp, Jp, Jwp)
            leg_fk_jac(t0 - eps * td, kin, k, pm_, Rm, Jm, Jwm)
            err["jacobian_dot_fd"] = max(err["jacobian_dot_fd"], np.abs((Jp - Jm) / (2 * eps) - dJv).max(),
                                         np.abs((Jwp - Jwm) / (2 * eps) - dJw).max())
            tk = _random_theta(robot, rng, knee_nonpositive=True)
            leg_fk(tk, kin, k, p, R)
            xd = np.ascontiguousarray(R[:, 0])
            for i in range(4):
                st = iks[k].solve_status(np.ascontiguousarray(p[i]), xd, i)
                e = np.inf if st != 0 else np.abs(iks[k].theta - tk).max()
                err["ik_roundtrip_rad"] = max(err["ik_roundtrip_rad"], e)
        # actuator maps
        x = rng.normal(size=10)
        y, z = np.empty(10), np.empty(10)
        for fwd, inv in ((act.actuator_from_joint_pos, act.joint_from_actuator_pos),
                         (act.actuator_from_joint_vel, act.joint_from_actuator_vel),
                         (act.actuator_from_joint_torque, act.joint_from_actuator_torque)):
            fwd(x, y)
            inv(y, z)
            err["actuator_roundtrip"] = max(err["actuator_roundtrip"], np.abs(z - x).max())
    import pinocchio as pin

    if robot.arms:
        err.update(arm_errors(robot, n, rng))
    else:
        err = {k: v for k, v in err.items() if not k.startswith("arms_")}
    err["mass_kg"] = max(abs(pin.computeTotalMass(pm) - robot.mass_total), abs(mm.body_mass.sum() - robot.mass_total))
    checks = {k: {"value": float(v), "tol": TOLERANCES[k], "ok": bool(v <= TOLERANCES[k])} for k, v in err.items()}
    # standing pose
    L = LegLimits.from_robot(robot)
    st = stand_metrics(robot, robot.joints.stand)
    viol = L.violations(robot.joints.stand)
    checks["stand_within_limits"] = {"value": "; ".join(viol) or "ok", "tol": None, "ok": not viol}
    checks["stand_com_offset_m"] = {"value": float(np.hypot(st["com_offset_x"], st["com_offset_y"])),
                                    "tol": TOLERANCES["stand_com_offset_m"]}
    checks["stand_foot_tilt_rad"] = {"value": st["foot_tilt"], "tol": TOLERANCES["stand_foot_tilt_rad"]}
    h = com_height
    if h is not None:
        checks["stand_com_height_m"] = {"value": abs(st["com_height"] - h), "tol": TOLERANCES["stand_com_height_m"],
                                        "target": h}
    for k in ("stand_com_offset_m", "stand_foot_tilt_rad", "stand_com_height_m"):
        if k in checks:
            checks[k]["ok"] = bool(checks[k]["value"] <= checks[k]["tol"])
    return {"ok": all(c["ok"] for c in checks.values()), "n": n, "seed": seed, "checks": checks,
            "stand": st, "mass_total": robot.mass_total}
