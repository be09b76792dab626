"""Open-loop LIP walking (dissertation section 2.3.3, eqs 2.152-2.165, figure 2.8): the LIP pattern generator
(:mod:`bruce.control.lip_pattern`) tracked by the leg IK alone, no feedback of any kind.

Pure component (no I/O, no clock). The pattern frame is the robot's start: origin at the midpoint of the feet, x
forward. Per tick (:meth:`OpenLoopWalker.step`, time since :meth:`reset`):

- CoM xy from the closed-form LIP / constant-velocity phases of the pattern (2.157-2.162), at the constant height of
  the standing pose; the base follows the CoM with the standing CoM offset (rotated by the body yaw), upright, its yaw
  interpolated between the body references (2.152).
- Single stance of step k: the CoP ``u_ref[k]`` foot stays; the other foot moves to its foothold at body reference
  k + 1 (2.154-2.155) along a cycloid in the plane (the dissertation's cycloidal interpolation) with a
  ``1 - cos`` lift of ``swing_height``; its yaw blends to the new body yaw. Double stance: both feet stay.
- Both feet (mid-foot point and toe direction) into the base frame, analytic IK, joint references with the
  finite-difference joint velocity. A failed IK keeps the previous references (counted in ``ik_failures``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from bruce import GRAVITY
from bruce.config import RobotConfig, dataclass_from_table, load_toml
from bruce.control.lip_pattern import LipPattern, _ds, _lip, lip_pattern
from bruce.control.rotations import rot_z
from bruce.model.pin_model import build_model


@dataclass(frozen=True)
class OpenLoopParams:
    """Figure 2.8's command (0.1 m/s forward, 0.1 rad/s yaw) with BRUCE's timing; ``com_height`` None = the standing
    pose's own CoM height (the LIP frequency follows from it)."""

    vx: float                      # m/s
    yaw_rate: float                # rad/s
    T_s: float                     # s, single stance per step
    T_d: float                     # s, double stance per step
    n_steps: int                   # body references after the first
    swing_height: float            # m
    start_delay: float             # s standing before the pattern starts
    joint_kp: float                # N m/rad
    joint_kd: float                # N m s/rad
    com_height: float | None = None   # m; None: absent from the file (the standing pose's own)


OPENLOOP_RANGES = {"vx": (-1.0, 1.0), "yaw_rate": (-2.0, 2.0), "T_s": (0.05, 2.0), "T_d": (0.0, 2.0),
                   "n_steps": (1, 1000), "swing_height": (0.0, 0.2), "start_delay": (0.0, 60.0),
                   "joint_kp": (0.0, 5000.0), "joint_kd": (0.0, 500.0), "com_height": (0.1, 1.0)}


def load_openloop_params(path: str | None = None) -> OpenLoopParams:
    """``[openloop]`` of ``config/demos.toml`` (or ``path``)."""
    return dataclass_from_table(OpenLoopParams, load_toml(path or "demos").get("openloop"), "demos.toml [openloop]",
                                OPENLOOP_RANGES, optional=("com_height",))


class OpenLoopWalker:
    """:meth:`reset` with the standing joint angles, then :meth:`step` every tick."""

    def __init__(self, robot: RobotConfig, params: OpenLoopParams) -> None:
        from bruce.model.ik import LegIK

        self.robot = robot
        self.params = params
        self.ik = [LegIK(robot, leg, check_limits=True) for leg in "rl"]
        self.q_ref = np.zeros(10)
        self.dq_ref = np.zeros(10)
        self.ik_failures = 0
        self.ready = False
        self.pattern: LipPattern | None = None
        self._segs: list[tuple[float, float, str, int]] = []

    @property
    def duration(self) -> float:
        """Pattern duration [s] (after ``start_delay``)."""
        return self._segs[-1][1] if self._segs else 0.0

    def reset(self, t: float, q_joints: np.ndarray) -> None:
        import pinocchio as pin

        from bruce.model.kinematics import fk

        p = self.params
        q_joints = np.asarray(q_joints, float)
        feet = [fk(self.robot, leg, q_joints[5 * i:5 * i + 5]) for i, leg in enumerate("rl")]
        mid = 0.5 * (feet[0]["mid"] + feet[1]["mid"])             # base frame
        model = build_model(self.robot)
        data = model.createData()
        q = np.zeros(model.nq)
        q[6] = 1.0
        q[7:] = q_joints
        c_b = pin.centerOfMass(model, data, q)                      # CoM, base frame (base upright)
        h = float(c_b[2] - mid[2]) if p.com_height is None else p.com_height
        self._omega = math.sqrt(GRAVITY / h)
        self._c_off = c_b - mid                                     # CoM above the feet midpoint (base axes)
        self._base_from_com = -c_b                                  # base origin relative to the CoM (base axes)
        d = float(feet[1]["mid"][1] - feet[0]["mid"][1])
        self._foot_z = float(mid[2])                               # mid-foot depth below the base [m]
        T = p.T_s + p.T_d
        steps = np.tile([p.vx * T, 0.0, p.yaw_rate * T], (p.n_steps, 1))
        self.pattern = pat = lip_pattern(steps, d, self._omega, p.T_s, p.T_d)
        # segments (start, end, kind, k): LIP on u0, then per step k single stance + double stance, LIP on uN
        segs = [(0.0, p.T_d, "u0", -1)]
        t0 = p.T_d
        for k in range(pat.u_ref.shape[0] - 1):
            segs += [(t0, t0 + p.T_s, "ss", k), (t0 + p.T_s, t0 + T, "ds", k)]
            t0 += T
        segs.append((t0, t0 + p.T_d, "uN", -1))
        self._segs = segs
        # state at each segment start, from the solved boundary states x_k (forward integration of the unstable LIP
        # over the whole pattern would amplify round-off by exp(omega T_s) per step)
        self._x_start = []
        for (a, b, kind, k) in segs:
            if kind == "u0":
                self._x_start.append(pat.x[0].copy())
            elif kind == "ss":
                self._x_start.append(pat.x[k + 1].copy())
            elif kind == "ds":
                self._x_start.append(_lip(pat.x[k + 1], pat.u_ref[k], self._omega, p.T_s))
            else:
                self._x_start.append(pat.x[pat.u_ref.shape[0]].copy())
        self._feet_xy = [pat.foot_r[0].copy(), pat.foot_l[0].copy()]
        self._t0 = float(t) + p.start_delay
        self._t_prev: float | None = None
        self.q_ref[:] = q_joints
        self.dq_ref[:] = 0.0
        self.ready = True

    def references(self, tp: float) -> tuple[np.ndarray, float, np.ndarray, np.ndarray]:
        """Pattern time ``tp`` [s] -> CoM xy, body yaw, feet positions (2, 3) and feet yaw (2,) in the pattern frame."""
        pat = self.pattern
        assert pat is not None
        p = self.params
        tp = min(max(tp, 0.0), self.duration)
        i = 0
        while i < len(self._segs) - 1 and tp >= self._segs[i][1]:
            i += 1
        a, b, kind, k = self._segs[i]
        s = tp - a
        x0 = self._x_start[i]
        u = pat.u0 if kind == "u0" else pat.uN if kind == "uN" else pat.u_ref[k] if kind == "ss" else None
        x = _lip(x0, u, self._omega, s) if u is not None else _ds(x0, s)
        body = pat.body
        n = body.shape[0]
        feet = np.zeros((2, 3))
        yaws = np.zeros(2)
        if kind == "u0":
            yaw = body[0, 2]
            pos = [pat.foot_r[0], pat.foot_l[0]]
            yaws[:] = body[0, 2]
        elif kind == "uN":                   # final double stance: the feet where the last step left them
            yaw = body[-1, 2]
            pos = [self._last_foot(0, n - 1), self._last_foot(1, n - 1)]
            yaws[:] = [self._last_yaw(0, n - 1), self._last_yaw(1, n - 1)]
        else:
            # stance foot of step k: left for even k (u_ref[k] = foot_l[k]); the swing foot goes to body k + 1
            sw = 0 if k % 2 == 0 else 1
            frac = s / (b - a) if kind == "ss" else 1.0
            yaw = body[k, 2] + (body[min(k + 1, n - 1), 2] - body[k, 2]) * (frac if kind == "ss" else 1.0)
            feet_to = [pat.foot_r[min(k + 1, n - 1)], pat.foot_l[min(k + 1, n - 1)]]
            last = [self._last_foot(0, k), self._last_foot(1, k)]
            pos = [last[0], last[1]]
            yaws[:] = [self._last_yaw(0, k), self._last_yaw(1, k)]
            cyc = (2.0 * math.pi * frac - math.sin(2.0 * math.pi * frac)) / (2.0 * math.pi)   # cycloid 0 -> 1
            pos[sw] = last[sw] + cyc * (feet_to[sw] - last[sw])
            yaws[sw] = yaws[sw] + cyc * (body[min(k + 1, n - 1), 2] - yaws[sw])
            if kind == "ss":
                feet[sw, 2] = 0.5 * p.swing_height * (1.0 - math.cos(2.0 * math.pi * frac))
        for i_leg in range(2):
            feet[i_leg, :2] = pos[i_leg]
        return x[:2], float(yaw), feet, yaws

    def _last_foot(self, leg: int, k: int) -> np.ndarray:
        """Where foot ``leg`` is before single stance ``k``: its body-reference position when it last moved."""
        pat = self.pattern
        assert pat is not None                # built by reset(), before any step()
        src = pat.foot_r if leg == 0 else pat.foot_l
        sw = 0 if k % 2 == 0 else 1
        if leg == sw:                        # it last moved in step k - 2 (to body k - 1), or never (body 0)
            return src[max(k - 1, 0)]
        return src[k]                        # the stance foot moved in step k - 1 to body k (or is at body 0)

    def _last_yaw(self, leg: int, k: int) -> float:
        assert self.pattern is not None
        body = self.pattern.body
        sw = 0 if k % 2 == 0 else 1
        return float(body[max(k - 1, 0), 2] if leg == sw else body[k, 2])

    def step(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Joint references ``(q_ref, dq_ref)`` (10,) at time ``t`` [s]."""
        c_xy, yaw, feet, yaws = self.references(float(t) - self._t0)
        Rz = rot_z(yaw)
        com = np.array([c_xy[0], c_xy[1], 0.0])
        # base xy in the pattern frame: the CoM plus the standing base-from-CoM offset, rotated by the body yaw; the
        # base height is constant (the feet stay at their standing depth below it, plus the swing lift)
        p_base = com + Rz @ self._base_from_com
        q_prev = self.q_ref.copy()
        for i in range(2):
            pf = np.array([feet[i, 0], feet[i, 1], feet[i, 2]])
            p_b = Rz.T @ (pf - p_base)
            p_b[2] = self._foot_z + feet[i, 2]
            x_b = Rz.T @ np.array([math.cos(yaws[i]), math.sin(yaws[i]), 0.0])
            ik = self.ik[i]
            if ik.solve_status(p_b, x_b, 1) == 0:
                self.q_ref[5 * i:5 * i + 5] = ik.theta
            else:
                self.ik_failures += 1
        dt = 0.0 if self._t_prev is None else float(t) - self._t_prev
        self._t_prev = float(t)
        self.dq_ref[:] = (self.q_ref - q_prev) / dt if dt > 0 else 0.0
        return self.q_ref, self.dq_ref
