"""The QP whole-body controller of dissertation section 4.4 (pure component: no I/O, no clocks).

Per tick (:meth:`WholeBodyController.step`):

1. Model terms at the estimated state (:class:`bruce.model.dynamics.RobotDynamics`).
2. Phase tables (weights, gains, contact normal-force bounds) blended from the previous phase's values over
   ``transition.ramp_s`` after a phase change (4.4.6, no chatter).
3. Task rows (33 x 16, layout :data:`bruce.control.wbc.params.ROWS`): centroidal angular-momentum damping (4.30),
   linear momentum (CoM, CMM rows as Jacobian), torso orientation (4.28, world axes), zero acceleration of the four
   contact points (4.32, soft), swing ankle position (4.27) and swing foot pitch/yaw (foot frame).
4. The QP (4.44-4.50) on OSQP (:class:`bruce.control.wbc.qp.WbcQP`), updated in place.
5. Joint torques (4.29), clamped to the actuator torque/current limit in actuator space (saturation counted); joint references: stance legs hold the
   one-tick prediction, the swing leg gets the IK compensation (4.43).
6. Safety: a failed solve gives the last good torque for a few ticks, then gravity compensation, with joint damping;
   excessive tilt or lost contact latches a damping command (vendor rules, ``[safety]`` in wbc.toml).
"""

from __future__ import annotations

import math
from typing import cast

import numpy as np

from bruce.config import RobotConfig
from bruce.control.contact import stance_legs
from bruce.enums import Phase
from bruce.control.rotations import rot_y, rot_z
from bruce.control.wbc.kernels import (N_TABLES, TABLE_OFFSETS, all_finite, any_true, assemble_tasks, blend_packed,
                                       clamp_actuator_torques, clamp_into, fill_qp, joint_references, joint_torques, pd_references,
                                       solution_outputs, table_views, tasks_and_qp)
from bruce.control.wbc.command import MODE_DAMPING, MODE_PD, WbcCommand
from bruce.control.wbc.params import N_ROWS, ROWS, WbcParams, torque_limit
from bruce.control.wbc.qp import NQDD, WbcQP
from bruce.control.wbc.references import WbcReferences
from bruce.control.wbc.swing_ik import ClosedFormSwingIK, SwingLegIK
from bruce.model.dynamics import RobotDynamics

_DT_MAX = 0.02
_FLIGHT = int(Phase.FLIGHT)


class WholeBodyController:
    """Weighted-QP whole-body controller. ``step`` returns the same :class:`WbcCommand` object every tick."""

    def __init__(self, robot: RobotConfig, params: WbcParams, ik: SwingLegIK | None = None):
        """``params``: :func:`bruce.control.wbc.params.load_wbc_params` (config/wbc.toml); ``ik``: the swing-leg IK
        (default the closed form of the robot's legs)."""
        self.robot = robot
        self.params = p = params
        self.dyn = RobotDynamics(robot, points="closed_form")
        self.qp = WbcQP(p.mu, p.osqp, p.residual_check)
        self.ik: SwingLegIK = ik or ClosedFormSwingIK(robot)
        self.tau_max = torque_limit(robot, p)
        self.cmd = WbcCommand()
        self.J = np.zeros((N_ROWS, NQDD))      # stacked task Jacobian
        self.e = np.zeros(N_ROWS)              # desired task acceleration minus drift
        tab = self._table = p.phases[int(Phase.DOUBLE)]
        # the working tables (weights, kp, kd, fz_min, fz_max) are views of one packed array (the kernels take it
        # as one argument: bruce.control.wbc.kernels.TABLE_OFFSETS)
        self._tables = np.zeros(N_TABLES)
        self._w, self._kp, self._kd, self._fzmin, self._fzmax = table_views(self._tables)
        for o, src in zip(TABLE_OFFSETS, (tab.w, tab.kp, tab.kd, tab.fz_min, tab.fz_max)):
            self._tables[o:o + src.size] = src
        # blended (ungated) phase values, packed the same way; the working tables are these times the contact gate
        self._blend_buf = self._tables.copy()
        self._from_buf = self._tables.copy()
        self._mu_from = self._mu = tab.mu     # friction coefficient, blended like the tables
        self._ramp = 1.0
        self._phase = int(Phase.DOUBLE)
        self._t_prev: float | None = None
        self._dt = 0.0
        self._last_good_tau = np.zeros(10)
        self._fail_streak = 0
        self._tilt_time = 0.0
        self._no_contact_time = 0.0
        self._theta_ik = np.zeros((2, 5))
        self._ik_valid = np.zeros(2, dtype=bool)
        self._dtheta_ik = np.zeros((2, 5))
        self._tau = np.zeros(10)
        self._kappa = np.zeros(10)
        self._eye16 = np.eye(NQDD)
        self._gate = np.ones(1)               # contact gate (any foot switch closed), ramped like the phases
        self._stance = {int(ph): stance_legs(ph) for ph in Phase}
        self._stance_arr = {ph: np.array(st, dtype=np.bool_) for ph, st in self._stance.items()}
        self._qdd_zero = np.zeros(NQDD)
        # the joint-reference kernel (closed-form swing IK only; another IK keeps the Python loop): PD gain rows
        # stance kp, stance kd, swing kp, swing kd (copies of the parameters, which are frozen)
        self._cf_ik = type(self.ik) is ClosedFormSwingIK
        self._gains = np.array([p.stance_kp, p.stance_kd, p.swing_kp, p.swing_kd], dtype=float)
        self._refs = [np.zeros(0)] * 12        # the tick's references as contiguous float arrays (_contiguous_refs)

    def reset(self) -> None:
        """Clear the latched safety stop and the timers (e.g. after the robot is put back on its feet)."""
        s = self.cmd.status
        s.safety_stop = False
        s.safety_reason = ""
        self._tilt_time = 0.0
        self._no_contact_time = 0.0
        self._fail_streak = 0
        self._t_prev = None

    # ------------------------------------------------------------------ phase blending (4.4.6)
    def _update_phase(self, phase: int, gait: int, first: bool) -> None:
        p = self.params
        tab = p.table(gait, phase)
        if first:                       # the first tick starts in the requested phase, no blend
            self._phase = phase
            self._ramp = 1.0
        elif phase != self._phase or tab is not self._table:   # a new phase, or the same phase of another gait
            self._from_buf[:] = self._blend_buf
            self._mu_from = self._mu
            self._phase = phase
            self._ramp = 0.0
        self._table = tab
        tgt = (tab.w, tab.kp, tab.kd, tab.fz_min, tab.fz_max)
        if p.ramp_s > 0.0 and self._ramp < 1.0:
            self._ramp = min(1.0, self._ramp + self._dt / p.ramp_s)
        else:
            self._ramp = 1.0
        s = self._ramp
        self._mu = tab.mu if first else (1.0 - s) * self._mu_from + s * tab.mu
        self.qp.set_mu(self._mu)
        blend_packed(s, self._from_buf, *tgt, self._blend_buf, self._tables)   # the 2 x 5 array updates

    def _apply_contact_gate(self, est, first: bool) -> None:
        """When NO foot switch is closed (robot lifted or airborne while the phase says stance), the contact rows'
        weights and the normal-force bounds are scaled toward zero (ramped over ramp_s), so the QP does not push on
        ground that is not there; they come back when any switch closes. A single stance foot rocking open while
        the other foot is down keeps its contact task (the phase rules). ``qp.gate_contacts = false`` disables it."""
        p = self.params
        if not p.gate_contacts:
            return
        step = 1.0 if (first or p.ramp_s <= 0.0) else self._dt / p.ramp_s
        g = self._gate[0]
        g = min(1.0, g + step) if any_true(est.contacts) else max(0.0, g - step)
        self._gate[:] = g
        if g < 1.0:
            self._w[ROWS["contact_r"]] *= g
            self._w[ROWS["contact_l"]] *= g
            self._fzmin *= g
            self._fzmax *= g

    # ------------------------------------------------------------------ tasks
    def _assemble_tasks(self, ref: WbcReferences) -> None:
        """Task rows (numba, :func:`bruce.control.wbc.kernels.assemble_tasks`):

        - angular momentum (rows 0-2): ``A_G[3:]``, target ``-Kd k_G`` (4.30);
        - linear momentum (3-5): ``A_G[:3]``, target ``m (a_ref + Kp (c_ref - c) + Kd (v_ref - cdot))``;
        - torso (6-8): ``[0 R_wb 0]``, target ``dw_ref + Kp Log(R_ref R^T) + Kd (w_ref - R w_bb)`` (world axes);
        - contacts (9-20): ``J_c``, target 0 (4.32);
        - swing ankles (21-26): ``J_a``, PD on the world ankle position (4.27);
        - swing foot orientation (27-32): ``R_f^T J_w``, PD on ``Log(R_f^T Rz(yaw) Ry(pitch))`` (foot frame, 4.28).
        """
        d = self.dyn
        assemble_tasks(d.mass, d.v, d.A_G, d.A_G_dot_v, d.p_com, d.v_com, d.R_wb, d.J_c, d.Jdv_c, d.p_a, d.J_a,
                       d.Jdv_a, d.R_f, d.J_w_f, d.Jdw_f, self._r3(ref.p_com), self._r3(ref.v_com),
                       self._r3(ref.a_com), np.ascontiguousarray(ref.R_torso, dtype=float), self._r3(ref.w_torso),
                       self._r3(ref.dw_torso), np.ascontiguousarray(ref.p_ankle, dtype=float),
                       np.ascontiguousarray(ref.v_ankle, dtype=float), np.ascontiguousarray(ref.a_ankle, dtype=float),
                       np.ascontiguousarray(ref.foot_yaw, dtype=float),
                       np.ascontiguousarray(ref.foot_yaw_rate, dtype=float),
                       np.ascontiguousarray(ref.foot_pitch, dtype=float), self._kp, self._kd, self.J, self.e)

    @staticmethod
    def _r3(x) -> np.ndarray:
        return np.ascontiguousarray(x, dtype=float)

    def _contiguous_refs(self, ref: WbcReferences) -> list:
        """The 12 reference arrays as C-contiguous float arrays (the kernels' argument types), in
        :func:`bruce.control.wbc.kernels.tasks_and_qp` order."""
        c = np.ascontiguousarray
        r = self._refs
        r[0], r[1], r[2] = c(ref.p_com, dtype=float), c(ref.v_com, dtype=float), c(ref.a_com, dtype=float)
        r[3], r[4], r[5] = c(ref.R_torso, dtype=float), c(ref.w_torso, dtype=float), c(ref.dw_torso, dtype=float)
        r[6], r[7], r[8] = c(ref.p_ankle, dtype=float), c(ref.v_ankle, dtype=float), c(ref.a_ankle, dtype=float)
        r[9], r[10] = c(ref.foot_yaw, dtype=float), c(ref.foot_yaw_rate, dtype=float)
        r[11] = c(ref.foot_pitch, dtype=float)
        return r

    def _tasks_and_qp(self, r: list) -> bool:
        """:meth:`_assemble_tasks`, :meth:`_fill_qp` and the QP's validation/packing in one kernel; returns the
        validity for :meth:`WbcQP.solve_packed`."""
        d, p, qp = self.dyn, self.params, self.qp
        return bool(tasks_and_qp(d.mass, d.packed, r[0], r[1], r[2], r[3], r[4], r[5], r[6], r[7], r[8], r[9],
                                 r[10], r[11], self._tables, p.w_qdd, p.w_f, self.J, self.e, *qp.packed_data))

    def _fill_qp(self) -> None:
        d, p, qp = self.dyn, self.params, self.qp
        fill_qp(self.J, self.e, self._w, p.w_qdd, p.w_f, d.H, d.Cv_G, d.J_c, self._fzmin, self._fzmax, qp.P, qp.q,
                qp.A, qp.l, qp.u)

    # ------------------------------------------------------------------ outputs
    def _torques_from(self, qdd: np.ndarray, f: np.ndarray, out: np.ndarray) -> None:
        d = self.dyn
        joint_torques(d.H, d.Cv_G, d.J_c, np.ascontiguousarray(qdd, dtype=float), np.ascontiguousarray(f, dtype=float),
                      out)

    def _gravity_compensation(self, out: np.ndarray) -> None:
        """Static torques for qdd = 0 with the weight shared equally by the phase's stance contact points
        (zero if none)."""
        active = self._fzmax > 0.0
        n = int(active.sum())
        if n == 0:
            out[:] = 0.0
            return
        f = np.zeros(12)
        f[2::3][active] = self.dyn.weight / n
        self._torques_from(np.zeros(NQDD), f, out)

    def _clamp(self, tau: np.ndarray) -> int:
        """Clamp in ACTUATOR space (the hip differential and the knee/ankle linkage couple the joints, so the
        current limit binds on the motor torques kappa = V^T tau), then map back. Returns the number of clamped
        actuators."""
        return int(clamp_actuator_torques(tau, float(self.tau_max), self._kappa))

    def _joint_references_cf(self, est, r: list, qdd: np.ndarray) -> None:
        """:meth:`_joint_references` for the closed-form swing IK in one kernel
        (:func:`bruce.control.wbc.kernels.joint_references`; ``r``: :meth:`_contiguous_refs`)."""
        c, ik = self.cmd, cast(ClosedFormSwingIK, self.ik)     # only called when it is (``_cf_ik``)
        cc = np.ascontiguousarray
        joint_references(est.q_joints, est.dq_joints, qdd, self._dt, self._stance_arr[self._phase], self._gains,
                         self.params.swing_ik, cc(est.R_wb, dtype=float), cc(est.p_wb, dtype=float),
                         cc(est.v_wb, dtype=float), cc(est.w_bb, dtype=float), r[6], r[7], r[9], r[10], r[11],
                         *ik.kernel_args, self._theta_ik, self._dtheta_ik,
                         self._ik_valid, c.q_ref, c.dq_ref, c.kp, c.kd)

    def _joint_references(self, est, ref: WbcReferences, qdd: np.ndarray) -> None:
        p, c = self.params, self.cmd
        dt = self._dt
        q, dq = est.q_joints, est.dq_joints
        pd_references(q, dq, qdd, dt, c.q_ref, c.dq_ref)
        stance = self._stance[self._phase]
        refs = getattr(self.ik, "references", None)
        R = est.R_wb
        for i in range(2):
            sl = slice(5 * i, 5 * i + 5)
            if stance[i]:
                c.kp[sl] = p.stance_kp
                c.kd[sl] = p.stance_kd
                self._ik_valid[i] = False
                continue
            c.kp[sl] = p.swing_kp
            c.kd[sl] = p.swing_kd
            if not p.swing_ik:
                continue
            if refs is not None:                        # one-kernel path (ClosedFormSwingIK)
                ok = refs(i, R, est.p_wb, est.v_wb, est.w_bb, ref.p_ankle[i], ref.v_ankle[i],
                                        float(ref.foot_yaw[i]), float(ref.foot_yaw_rate[i]),
                                        float(ref.foot_pitch[i]), self._theta_ik[i], self._dtheta_ik[i])
                if ok:
                    c.q_ref[sl] = self._theta_ik[i]
                    c.dq_ref[sl] = self._dtheta_ik[i]
                continue
            p_ab = R.T @ (ref.p_ankle[i] - est.p_wb)
            R_bf = R.T @ rot_z(float(ref.foot_yaw[i])) @ rot_y(float(ref.foot_pitch[i]))
            theta0 = self._theta_ik[i] if self._ik_valid[i] else q[sl]
            ok = self.ik.solve(i, p_ab, R_bf, theta0, self._theta_ik[i])
            self._ik_valid[i] = ok
            if not ok:
                continue
            w_b = est.w_bb
            v_ab = R.T @ (ref.v_ankle[i] - est.v_wb) - np.cross(w_b, p_ab)
            w_bf = R.T @ np.array([0.0, 0.0, float(ref.foot_yaw_rate[i])]) - w_b
            if self.ik.velocity(i, self._theta_ik[i], v_ab, w_bf, self._dtheta_ik[i]):
                c.q_ref[sl] = self._theta_ik[i]
                c.dq_ref[sl] = self._dtheta_ik[i]

    def _safety(self, est, phase: int) -> str:
        p = self.params
        dt = self._dt
        tilt = math.degrees(math.acos(min(1.0, max(-1.0, float(est.R_wb[2, 2])))))
        self._tilt_time = self._tilt_time + dt if tilt > p.tilt_max_deg else 0.0
        if phase != _FLIGHT and not any_true(est.contacts):
            self._no_contact_time += dt
        else:
            self._no_contact_time = 0.0
        if self._tilt_time > p.tilt_time_s:
            return f"tilt {tilt:.0f} deg > {p.tilt_max_deg:.0f} deg for {p.tilt_time_s} s"
        if self._no_contact_time > p.no_contact_time_s:
            return f"no foot contact for {p.no_contact_time_s} s outside flight"
        return ""

    # ------------------------------------------------------------------ the tick
    def step(self, t: float, est, ref: WbcReferences) -> WbcCommand:
        """One control tick for the estimated state ``est`` (:class:`bruce.control.estimator.EstimatorOutput`) and
        the references ``ref`` at time ``t`` [s]."""
        p, c = self.params, self.cmd
        s = c.status
        s.ticks += 1
        c.t = float(t)
        t_prev = self._t_prev
        first = t_prev is None
        self._dt = 0.0 if t_prev is None else float(min(max(t - t_prev, 0.0), _DT_MAX))  # np.clip of a scalar: ~5 us
        self._t_prev = float(t)
        phase = int(ref.phase)
        if phase not in p.phases:
            phase = int(Phase.DOUBLE)
        finite = bool(all_finite(est.q, est.v))
        if finite and not s.safety_stop:
            reason = self._safety(est, phase)
            if reason:
                s.safety_stop = True
                s.safety_reason = reason
        if s.safety_stop or not finite:
            return self._damping(est, finite)
        self.dyn.update(est.q, est.v)
        self._update_phase(phase, int(ref.gait), first)
        self._apply_contact_gate(est, first)
        r = self._contiguous_refs(ref)
        res = self.qp.solve_packed(self._tasks_and_qp(r))
        s.solver_ok = res.ok
        s.solver_status = res.status
        s.solver_iterations = res.iterations
        tau = self._tau
        # torques from the solution; the last good torque is kept when they are finite
        if res.ok and solution_outputs(self.qp.x, self.dyn.packed, c.qdd, c.forces, tau, self._last_good_tau):
            self._fail_streak = 0
            s.fallback = False
            if self._cf_ik:
                self._joint_references_cf(est, r, c.qdd)
            else:
                self._joint_references(est, ref, c.qdd)
            c.mode = MODE_PD
        else:
            s.solver_failures += 1
            self._fail_streak += 1
            s.fallback = True
            s.fallback_ticks += 1
            if self._fail_streak <= p.max_solver_fail_hold:
                tau[:] = self._last_good_tau
            else:
                self._gravity_compensation(tau)
            if not all_finite(tau, tau):
                tau[:] = 0.0
            c.qdd[:] = 0.0
            c.forces[:] = 0.0
            c.mode = MODE_PD
            c.q_ref[:] = est.q_joints
            c.dq_ref[:] = 0.0
            c.kp[:] = 0.0
            c.kd[:] = p.fallback_kd
        sat = int(clamp_into(tau, float(self.tau_max), self._kappa, c.tau_ff))    # _clamp, then tau_ff = tau
        s.saturated = sat
        if sat:
            s.saturation_ticks += 1
            s.saturated_joints += sat
        return c

    def _damping(self, est, finite: bool) -> WbcCommand:
        c, s = self.cmd, self.cmd.status
        s.fallback = True
        s.fallback_ticks += 1
        s.solver_ok = False
        s.saturated = 0
        c.mode = MODE_DAMPING
        c.tau_ff[:] = 0.0
        c.q_ref[:] = est.q_joints if finite and np.all(np.isfinite(est.q_joints)) else 0.0
        c.dq_ref[:] = 0.0
        c.kp[:] = 0.0
        c.kd[:] = self.params.fallback_kd
        c.qdd[:] = 0.0
        c.forces[:] = 0.0
        return c
