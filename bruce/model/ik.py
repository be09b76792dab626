"""Analytic leg inverse kinematics (dissertation eqs. 2.87-2.113), compiled with numba.

Given, in the base frame, the position ``p`` [m] of one foot point (``toe``, ``mid``, ``heel`` or ``ankle``, see
:mod:`bruce.model.kinematics`) and the foot's x direction ``x_dir`` (toe direction, first column of ``^bR_f``; any
non-zero length), find the five DH angles. The leg has 5 DoF, so the foot's roll about ``x_dir`` is not chosen: it
follows from the leg plane. The branch is the dissertation's (theta_1 ~ -pi/2 with s_1 < 0, s_2 > 0, knee
theta_4 <= 0).

Deviations from the printed equations (same solution on the dissertation's branch):

- theta_1, theta_2 (2.101-2.102) are taken from the leg-plane normal ``z_3 = [c1 s2, s1 s2, c2]``, parallel to
  ``(p - hip) x x_dir = [k2, -k1, kz]``, with its sign chosen so that ``s1 <= 0`` as the text prescribes. Printed
  ``atan2(-k1, k2)`` gives that only while the foot direction stays on one side of the hip-to-foot line; with the
  hip pitched beyond ~90 deg (inside the joint limits) it silently picks the mirrored branch and the IK fails.
- ``s345`` (2.109) and the first term of ``k3`` (2.110) use the branch-free combinations
  ``s345 = s2 r31 - c2 (r11 c1 + r21 s1)`` and ``A = -s2 (pz + hz) + c2 ((px - hx) c1 + (py - hy) s1)``, which equal
  both printed cases (``s2^2 + c2^2 = 1``) and avoid the division by ``s2`` or ``c2``.

Only the knee branch ``theta_4 <= 0`` is returned (2.97); a hyperextended target (theta_4 in (0, 0.25], inside the
joint limits) comes back on the flexed branch or fails the limit check.

The kernel :func:`leg_ik` never raises and never returns NaN: it returns a status code (:data:`OK` and the others
below) and, on success, writes ``theta``; the result is verified by forward kinematics. :func:`ik` and
:class:`LegIK` raise :class:`IKError` (a :class:`bruce.errors.UserError`) naming the target on failure.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from bruce.config import RobotConfig
from bruce.errors import UserError
from bruce.model.kinematics import _hy, _rotation, kin_params, leg_index, point_fk, point_offsets
from bruce.model.limits import JOINT_NAMES, LegLimits, limit_params, violation
from bruce.enums import FOOT_POINTS

OK = 0
BAD_INPUT = 1          # non-finite position or direction
BAD_DIRECTION = 2      # zero-length direction
DEGENERATE = 3         # x_dir parallel to the hip -> point line: hip yaw undefined
UNREACHABLE = 4        # the ankle would be farther than a3 + a4 (or closer than |a3 - a4|) from the hip pitch axis
NO_SOLUTION = 5        # the analytic branch does not reproduce the target (e.g. target above the hip)
LIMIT = 10             # 10 + joint index (0..4), or 15 for the knee-dependent ankle range

POSITION_TOL = 1e-7    # [m] FK of the solution must reproduce the target this well
DIRECTION_TOL = 1e-7   # [-] on the unit foot x direction


class IKError(UserError):
    """The IK target is unreachable, degenerate, or its solution violates joint limits."""


@njit(cache=True)
def _wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


@njit(cache=True)
def leg_ik(p, x_dir, kin, lim, leg, point, check_limits, theta) -> int:
    """Solve one leg. ``p`` (3) target of foot point index ``point`` (FOOT_POINTS order), ``x_dir`` (3) foot x
    direction, both base frame; ``kin`` from :func:`bruce.model.kinematics.kin_params`, ``lim`` from
    :func:`bruce.model.limits.limit_params`; ``leg`` 0 right / 1 left. Writes ``theta`` (5) and returns :data:`OK`,
    or returns an error code (``theta`` then holds no meaningful angles, but no NaN; for :data:`UNREACHABLE`,
    ``theta[0]`` is the hip-pitch-to-ankle distance the target needs [m])."""
    for i in range(5):
        theta[i] = 0.0
    for i in range(3):
        if not (math.isfinite(p[i]) and math.isfinite(x_dir[i])):
            return BAD_INPUT
    n = math.sqrt(x_dir[0] ** 2 + x_dir[1] ** 2 + x_dir[2] ** 2)
    if n < 1e-9:
        return BAD_DIRECTION
    r11, r21, r31 = x_dir[0] / n, x_dir[1] / n, x_dir[2] / n
    hx, hz, d2, a3, a4 = kin[0], kin[2], kin[3], kin[4], kin[5]
    hyl = _hy(kin, leg)
    a5, a6 = point_offsets(kin, point)
    dx, dy, dz = p[0] - hx, p[1] - hyl, p[2] + hz
    k1 = dx * r31 - dz * r11                                       # 2.106
    k2 = dy * r31 - dz * r21                                       # 2.107
    if math.sqrt(k1 * k1 + k2 * k2) < 1e-9:
        return DEGENERATE
    # The leg-plane normal z_3 = [c1 s2, s1 s2, c2] is parallel to (p - hip) x x_dir = [k2, -k1, kz] (2.87-2.89).
    # Its sign is chosen so that s1 <= 0 (theta_1 in [-pi, 0], "the other solution is ignored"); then s2 >= 0.
    # For the nominal case this is exactly 2.101-2.102; written this way it also holds when the foot direction
    # passes the hip-to-foot line (hip pitch beyond ~90 deg), where atan2(-k1, k2) alone picks the mirrored branch.
    kz = dx * r21 - dy * r11
    sg = -1.0 if -k1 > 0.0 else 1.0
    zx, zy, zz = sg * k2, -sg * k1, sg * kz
    t1 = math.atan2(zy, zx)                                        # 2.101
    if t1 > 0.0:                                                   # only zy == +0 with zx < 0: pi == -pi
        t1 -= 2.0 * math.pi
    c1, s1 = math.cos(t1), math.sin(t1)
    t2 = math.atan2(math.sqrt(zx * zx + zy * zy), zz)              # 2.102 (from the plane normal)
    c2, s2 = math.cos(t2), math.sin(t2)
    c345 = r21 * c1 - r11 * s1                                     # 2.108
    s345 = s2 * r31 - c2 * (r11 * c1 + r21 * s1)                   # 2.109 (branch-free)
    big_a = -s2 * dz + c2 * (dx * c1 + dy * s1)
    k3 = -a5 * c345 + a6 * s345 + big_a                            # 2.110 (branch-free)
    k4 = dy * c1 - dx * s1 - a5 * s345 - a6 * c345 - d2            # 2.111
    c4 = (k3 * k3 + k4 * k4 - a3 * a3 - a4 * a4) / (2.0 * a3 * a4)  # 2.112
    if c4 > 1.0 + 1e-12 or c4 < -1.0 - 1e-12:
        theta[0] = math.sqrt(k3 * k3 + k4 * k4)    # the required hip-pitch-to-ankle distance, for the message
        return UNREACHABLE
    c4 = min(1.0, max(-1.0, c4))
    s4 = -math.sqrt(1.0 - c4 * c4)
    t4 = math.atan2(s4, c4)                                        # 2.103
    t3 = math.atan2((a3 + a4 * c4) * k4 - a4 * s4 * k3, (a3 + a4 * c4) * k3 + a4 * s4 * k4)  # 2.104
    t5 = _wrap(math.atan2(s345, c345) - t3 - t4)                   # 2.105
    theta[0], theta[1], theta[2], theta[3], theta[4] = t1, t2, t3, t4, t5
    # verify by forward kinematics (position of the point and the foot x direction)
    q = np.empty(3)
    point_fk(theta, kin, leg, a5, a6, q)
    R = np.empty((3, 3))
    t345 = t3 + t4 + t5
    _rotation(c1, s1, c2, s2, math.cos(t345), math.sin(t345), R)
    ep = math.sqrt((q[0] - p[0]) ** 2 + (q[1] - p[1]) ** 2 + (q[2] - p[2]) ** 2)
    ed = math.sqrt((R[0, 0] - r11) ** 2 + (R[1, 0] - r21) ** 2 + (R[2, 0] - r31) ** 2)
    if not (ep <= 1e-7 and ed <= 1e-7):
        return NO_SOLUTION
    if check_limits:
        v = violation(theta, lim, 1e-9)
        if v >= 0:
            return LIMIT + v
    return OK


def _vec(x) -> str:
    return "[" + ", ".join(f"{float(v):.4g}" for v in np.ravel(x)) + "]"


def explain(status: int, leg: str, point: str, p, x_dir, theta, robot: RobotConfig) -> str:
    """One-line message for a non-OK status of :func:`leg_ik`, naming the target."""
    side = "right" if leg_index(leg) == 0 else "left"
    target = f"IK target {point} of the {side} leg at p={_vec(p)} m, x_dir={_vec(x_dir)}"
    if status == BAD_INPUT:
        return f"{target}: position and direction must be finite"
    if status == BAD_DIRECTION:
        return f"{target}: invalid foot direction (zero length)"
    if status == DEGENERATE:
        return (f"{target}: invalid foot direction (hip yaw undefined: x_dir parallel to the hip-to-foot line, "
                "or the leg plane horizontal)")
    if status == UNREACHABLE:
        k = robot.kin
        return (f"{target}: unreachable (needs the ankle {float(theta[0]):.4f} m from the hip pitch axis; the leg "
                f"reaches {abs(k.a3 - k.a4):.4f}..{k.a3 + k.a4:.4f} m)")
    if status == NO_SOLUTION:
        return f"{target}: unreachable with the nominal leg branch (target above the hip or foot reversed)"
    if status >= LIMIT:
        v = LegLimits.from_robot(robot).violations(theta)
        what = v[0] if v else JOINT_NAMES[min(status - LIMIT, 4)]
        return f"{target}: solution violates joint limits ({what})"
    return f"{target}: IK failed (status {status})"


class LegIK:
    """Preallocated IK for one leg: :meth:`solve` returns a view of ``self.theta`` (overwritten by the next call)."""

    def __init__(self, robot: RobotConfig, leg: str, check_limits: bool = True):
        self.robot = robot
        self.leg_name = leg
        self.leg = leg_index(leg)
        self.kin = kin_params(robot)
        self.lim = limit_params(robot)
        self.check_limits = check_limits
        self.theta = np.zeros(5)

    def solve_status(self, p: np.ndarray, x_dir: np.ndarray, point: int = 1) -> int:
        """Kernel call only (no exception): status code, solution in ``self.theta``."""
        c = np.ascontiguousarray
        return leg_ik(c(p, dtype=np.float64), c(x_dir, dtype=np.float64), self.kin, self.lim, self.leg, int(point),
                      bool(self.check_limits), self.theta)

    def solve(self, p, x_dir, point: str = "mid") -> np.ndarray:
        """Joint angles for foot point ``point`` at ``p`` with foot x direction ``x_dir`` (base frame).
        Raises :class:`IKError` if there is no valid solution."""
        pi = _point_index(point)
        pp = np.ascontiguousarray(p, dtype=np.float64)
        xd = np.ascontiguousarray(x_dir, dtype=np.float64)
        if pp.shape != (3,) or xd.shape != (3,):
            raise IKError(f"IK target of the {self.leg_name} leg: p and x_dir need 3 values each")
        st = leg_ik(pp, xd, self.kin, self.lim, self.leg, pi, self.check_limits, self.theta)
        if st != OK:
            raise IKError(explain(st, self.leg_name, point, pp, xd, self.theta, self.robot))
        return self.theta


def _point_index(point: str) -> int:
    try:
        return FOOT_POINTS.index(point)
    except ValueError:
        raise IKError(f"unknown foot point {point!r}; expected one of {', '.join(FOOT_POINTS)}") from None


def ik(robot: RobotConfig, leg: str, p, x_dir, point: str = "mid", check_limits: bool = True) -> np.ndarray:
    """Convenience IK (allocating): a new array of the five DH angles. See :meth:`LegIK.solve`."""
    return LegIK(robot, leg, check_limits).solve(p, x_dir, point).copy()
