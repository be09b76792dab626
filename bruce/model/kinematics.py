"""Closed-form leg kinematics of BRUCE (dissertation section 2.3.1, eqs. 2.8-2.86), compiled with numba.

Everything is in the base frame ``b`` (x forward, y left, z up) and DH joint angles ``theta = [theta_1..theta_5]``
(hip yaw, hip roll, hip pitch, knee, ankle; eq. 2.7). One leg per call; ``leg`` is the index into
:data:`bruce.config.LEGS` (0 right, 1 left), which only changes the sign of ``h_y`` (eq. 2.8).

Foot points, in the order of :data:`bruce.model.structure.FOOT_POINTS` (``toe, mid, heel, ankle``), are the points
``[a5, a6, 0]`` of the ankle link frame {5}: ``a6 = a_toe, 0, -a_heel`` on the sole (``a5`` below the ankle axis) and
the ankle joint centre (``a5 = a6 = 0``). The foot frame ``f`` is ``^bR_f`` of eq. 2.26 (x toward the toe, z up
from the sole at the nominal pose); all four points share it.

Kernels (``cache=True``; they allocate nothing and write into the caller's arrays):

- :func:`leg_fk` ``(theta, kin, leg, p (4,3), R (3,3))``: point positions ``^bp`` [m] and ``^bR_f``;
- :func:`leg_fk_jac` ``(..., Jv (4,3,5), Jw (3,5))``: plus linear Jacobians ``d^bp/dtheta`` (eq. 2.31-2.50) and the
  angular Jacobian (eq. 2.67-2.70), so ``^bv = Jv thetadot`` [m/s] and ``^bw_f = Jw thetadot`` [rad/s];
- :func:`leg_fk_jac_dot` ``(theta, thetadot, kin, leg, p, R, Jv, Jw, dJv (4,3,5), dJw (3,5))``: plus their time
  derivatives (eqs. 2.51-2.66 and 2.71-2.86), so ``^ba = Jv thetadd + dJv thetadot``.

``kin`` is :meth:`bruce.config.Kinematics.as_array` (``[hx, hy, hz, d2, a3, a4, a5, a_toe, a_heel]``, see
:func:`kin_params`). Pass C-contiguous float64 arrays: numba compiles one version per argument layout, and e.g. a
pinocchio rotation (Fortran-ordered) or a column view ``R[:, 0]`` would compile a new one at its first call. The
wrapper classes (:class:`LegKinematics`, :class:`bruce.model.ik.LegIK`,
:class:`bruce.model.wholebody.WholeBodyKinematics`) convert their inputs. Call :func:`bruce.model.warmup.warm_up` (or import that module) before a real-time loop so no
call compiles or loads from the cache inside the loop.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from bruce.config import RobotConfig
from bruce.enums import FOOT_POINTS, LEGS

N_POINTS = 4
POINT_INDEX = {name: i for i, name in enumerate(FOOT_POINTS)}
"""Row of each foot point in the ``p``/``Jv``/``dJv`` outputs: toe 0, mid 1, heel 2, ankle 3."""


def kin_params(robot: RobotConfig) -> np.ndarray:
    """The ``kin`` array the kernels take: ``[hx, hy, hz, d2, a3, a4, a5, a_toe, a_heel]`` [m], hy positive."""
    return np.ascontiguousarray(robot.kin.as_array(), dtype=np.float64)


def leg_index(leg: str) -> int:
    """0 for the right leg (``"r"``/``"right"``), 1 for the left."""
    if leg in ("r", "right"):
        return 0
    if leg in ("l", "left"):
        return 1
    raise ValueError(f"leg must be one of r, l, right, left; got {leg!r}")


@njit(cache=True)
def point_offsets(kin: np.ndarray, point: int) -> tuple[float, float]:
    """``(a5, a6)`` of foot point ``point`` (index into FOOT_POINTS) in the ankle frame, eq. 2.10."""
    if point == 0:
        return kin[6], kin[7]
    if point == 1:
        return kin[6], 0.0
    if point == 2:
        return kin[6], -kin[8]
    return 0.0, 0.0


@njit(cache=True)
def _hy(kin: np.ndarray, leg: int) -> float:
    return -kin[1] if leg == 0 else kin[1]


@njit(cache=True)
def _rotation(c1, s1, c2, s2, c345, s345, R):
    """^bR_f, eqs. 2.12-2.20."""
    R[0, 0] = -c1 * c2 * s345 - s1 * c345
    R[1, 0] = -s1 * c2 * s345 + c1 * c345
    R[2, 0] = s2 * s345
    R[0, 1] = -c1 * s2
    R[1, 1] = -s1 * s2
    R[2, 1] = -c2
    R[0, 2] = -c1 * c2 * c345 + s1 * s345
    R[1, 2] = -s1 * c2 * c345 - c1 * s345
    R[2, 2] = s2 * c345


@njit(cache=True)
def _point(theta, thetadot, kin, hyl, a5, a6, p, J, dJ, level):
    """Position (eqs. 2.21-2.25), linear Jacobian (2.31-2.50) if level >= 1, its derivative (2.51-2.66) if 2."""
    c1, s1 = np.cos(theta[0]), np.sin(theta[0])
    c2, s2 = np.cos(theta[1]), np.sin(theta[1])
    c3, s3 = np.cos(theta[2]), np.sin(theta[2])
    c34, s34 = np.cos(theta[2] + theta[3]), np.sin(theta[2] + theta[3])
    t345 = theta[2] + theta[3] + theta[4]
    c345, s345 = np.cos(t345), np.sin(t345)
    hx, hz, d2, a3, a4 = kin[0], kin[2], kin[3], kin[4], kin[5]
    a56c = a5 * c345 - a6 * s345                      # 2.49
    a56s = a5 * s345 + a6 * c345                      # 2.50
    a456c = a4 * c34 + a56c                           # 2.47
    a456s = a4 * s34 + a56s                           # 2.48
    ac = a3 * c3 + a456c                              # a^c_3456, 2.24
    as_ = a3 * s3 + a456s                             # a^s_3456, 2.25
    b = d2 + as_
    p[0] = c1 * c2 * ac - s1 * b + hx                 # 2.21
    p[1] = s1 * c2 * ac + c1 * b + hyl                # 2.22
    p[2] = -s2 * ac - hz                              # 2.23
    if level < 1:
        return
    J[0, 0] = -s1 * c2 * ac - c1 * b                  # 2.32
    J[1, 0] = c1 * c2 * ac - s1 * b                   # 2.33
    J[2, 0] = 0.0                                     # 2.34
    J[0, 1] = -c1 * s2 * ac                           # 2.35
    J[1, 1] = -s1 * s2 * ac                           # 2.36
    J[2, 1] = -c2 * ac                                # 2.37
    J[0, 2] = -s1 * ac - c1 * c2 * as_                # 2.38
    J[1, 2] = c1 * ac - s1 * c2 * as_                 # 2.39
    J[2, 2] = s2 * as_                                # 2.40
    J[0, 3] = -s1 * a456c - c1 * c2 * a456s           # 2.41
    J[1, 3] = c1 * a456c - s1 * c2 * a456s            # 2.42
    J[2, 3] = s2 * a456s                              # 2.43
    J[0, 4] = -s1 * a56c - c1 * c2 * a56s             # 2.44
    J[1, 4] = c1 * a56c - s1 * c2 * a56s              # 2.45
    J[2, 4] = s2 * a56s                               # 2.46
    if level < 2:
        return
    d1, d2_, d3, d4, d5 = thetadot[0], thetadot[1], thetadot[2], thetadot[3], thetadot[4]
    d34 = d3 + d4
    d345 = d34 + d5
    vx = 0.0
    vy = 0.0
    for k in range(5):
        vx += J[0, k] * thetadot[k]
        vy += J[1, k] * thetadot[k]
    s_sum = as_ * d3 + a456s * d4 + a56s * d5
    c_sum = ac * d3 + a456c * d4 + a56c * d5
    e456 = s1 * a456s - c1 * c2 * a456c
    f456 = c1 * a456s + s1 * c2 * a456c
    e56 = s1 * a56s - c1 * c2 * a56c
    f56 = c1 * a56s + s1 * c2 * a56c
    dJ[0, 0] = -vy                                                                # 2.52
    dJ[1, 0] = vx                                                                 # 2.53
    dJ[2, 0] = 0.0                                                                # 2.54
    dJ[0, 1] = -J[1, 1] * d1 - c1 * c2 * ac * d2_ + c1 * s2 * s_sum               # 2.55
    dJ[1, 1] = J[0, 1] * d1 - s1 * c2 * ac * d2_ + s1 * s2 * s_sum                # 2.56
    dJ[2, 1] = s2 * ac * d2_ + c2 * s_sum                                         # 2.57
    dJ[0, 2] = (-J[1, 2] * d1 + c1 * s2 * as_ * d2_ - (J[1, 0] + s1 * d2) * d3
                + e456 * d4 + e56 * d5)                                           # 2.58
    dJ[1, 2] = (J[0, 2] * d1 + s1 * s2 * as_ * d2_ + (J[0, 0] + c1 * d2) * d3
                - f456 * d4 - f56 * d5)                                           # 2.59
    dJ[2, 2] = c2 * as_ * d2_ + s2 * c_sum                                        # 2.60
    dJ[0, 3] = -J[1, 3] * d1 + c1 * s2 * a456s * d2_ + e456 * d34 + e56 * d5      # 2.61
    dJ[1, 3] = J[0, 3] * d1 + s1 * s2 * a456s * d2_ - f456 * d34 - f56 * d5       # 2.62
    dJ[2, 3] = c2 * a456s * d2_ + s2 * a456c * d34 + s2 * a56c * d5               # 2.63
    dJ[0, 4] = -J[1, 4] * d1 + c1 * s2 * a56s * d2_ + e56 * d345                  # 2.64
    dJ[1, 4] = J[0, 4] * d1 + s1 * s2 * a56s * d2_ - f56 * d345                   # 2.65
    dJ[2, 4] = c2 * a56s * d2_ + s2 * a56c * d345                                 # 2.66


@njit(cache=True)
def _angular(theta, thetadot, Jw, dJw, level):
    """Angular Jacobian (eqs. 2.67-2.70) and its derivative (2.71-2.86) if level >= 2."""
    c1, s1 = np.cos(theta[0]), np.sin(theta[0])
    c2, s2 = np.cos(theta[1]), np.sin(theta[1])
    Jw[0, 0] = 0.0
    Jw[1, 0] = 0.0
    Jw[2, 0] = 1.0
    Jw[0, 1] = -s1
    Jw[1, 1] = c1
    Jw[2, 1] = 0.0
    for k in range(2, 5):
        Jw[0, k] = c1 * s2
        Jw[1, k] = s1 * s2
        Jw[2, k] = c2
    if level < 2:
        return
    d1, d2 = thetadot[0], thetadot[1]
    for r in range(3):
        dJw[r, 0] = 0.0
    dJw[0, 1] = -c1 * d1
    dJw[1, 1] = -s1 * d1
    dJw[2, 1] = 0.0
    for k in range(2, 5):
        dJw[0, k] = -s1 * s2 * d1 + c1 * c2 * d2
        dJw[1, k] = c1 * s2 * d1 + s1 * c2 * d2
        dJw[2, k] = -s2 * d2


@njit(cache=True)
def _leg(theta, thetadot, kin, leg, p, R, Jv, Jw, dJv, dJw, level):
    hyl = _hy(kin, leg)
    for i in range(N_POINTS):
        a5, a6 = point_offsets(kin, i)
        _point(theta, thetadot, kin, hyl, a5, a6, p[i], Jv[i], dJv[i], level)
    c1, s1 = np.cos(theta[0]), np.sin(theta[0])
    c2, s2 = np.cos(theta[1]), np.sin(theta[1])
    t345 = theta[2] + theta[3] + theta[4]
    _rotation(c1, s1, c2, s2, np.cos(t345), np.sin(t345), R)
    if level >= 1:
        _angular(theta, thetadot, Jw, dJw, level)


@njit(cache=True)
def leg_fk(theta, kin, leg, p, R):
    """Foot point positions ``p`` (4x3, base frame, m) and foot orientation ``R`` (^bR_f) of one leg."""
    hyl = _hy(kin, leg)
    for i in range(N_POINTS):
        a5, a6 = point_offsets(kin, i)
        _point(theta, theta, kin, hyl, a5, a6, p[i], R, R, 0)
    c1, s1 = np.cos(theta[0]), np.sin(theta[0])
    c2, s2 = np.cos(theta[1]), np.sin(theta[1])
    t345 = theta[2] + theta[3] + theta[4]
    _rotation(c1, s1, c2, s2, np.cos(t345), np.sin(t345), R)


@njit(cache=True)
def leg_fk_jac(theta, kin, leg, p, R, Jv, Jw):
    """:func:`leg_fk` plus linear Jacobians ``Jv`` (4x3x5) of the points and the angular Jacobian ``Jw`` (3x5)."""
    _leg(theta, theta, kin, leg, p, R, Jv, Jw, Jv, Jw, 1)


@njit(cache=True)
def leg_fk_jac_dot(theta, thetadot, kin, leg, p, R, Jv, Jw, dJv, dJw):
    """:func:`leg_fk_jac` plus the time derivatives ``dJv`` (4x3x5) and ``dJw`` (3x5) at joint rates ``thetadot``."""
    _leg(theta, thetadot, kin, leg, p, R, Jv, Jw, dJv, dJw, 2)


@njit(cache=True)
def point_fk(theta, kin, leg, a5, a6, p):
    """Position (base frame) of the ankle-frame point ``[a5, a6, 0]`` of one leg (used by IK to verify)."""
    _point(theta, theta, kin, _hy(kin, leg), a5, a6, p, p.reshape(3, 1), p.reshape(3, 1), 0)


class LegKinematics:
    """Preallocated outputs for one leg, for callers that prefer attributes to output arguments.

    After :meth:`update` (``theta``, optionally ``thetadot``): ``p`` (4x3), ``R`` (3x3), ``Jv`` (4x3x5), ``Jw`` (3x5),
    ``dJv`` (4x3x5), ``dJw`` (3x5), rows of ``p``/``Jv``/``dJv`` in :data:`POINT_INDEX` order. Arrays are overwritten
    by the next call.
    """

    def __init__(self, robot: RobotConfig, leg: str):
        self.leg = leg_index(leg)
        self.kin = kin_params(robot)
        self.p = np.zeros((N_POINTS, 3))
        self.R = np.zeros((3, 3))
        self.Jv = np.zeros((N_POINTS, 3, 5))
        self.Jw = np.zeros((3, 5))
        self.dJv = np.zeros((N_POINTS, 3, 5))
        self.dJw = np.zeros((3, 5))

    def update(self, theta: np.ndarray, thetadot: np.ndarray | None = None) -> None:
        th = np.ascontiguousarray(theta, dtype=np.float64)
        if thetadot is None:
            leg_fk_jac(th, self.kin, self.leg, self.p, self.R, self.Jv, self.Jw)
        else:
            leg_fk_jac_dot(th, np.ascontiguousarray(thetadot, dtype=np.float64), self.kin, self.leg, self.p, self.R,
                           self.Jv, self.Jw, self.dJv, self.dJw)


def fk(robot: RobotConfig, leg: str, theta) -> dict[str, np.ndarray]:
    """Convenience (allocating) FK: ``{"toe", "mid", "heel", "ankle": (3,), "R": (3,3)}`` in the base frame."""
    th = np.ascontiguousarray(theta, dtype=np.float64)
    if th.shape != (5,):
        raise ValueError(f"theta must have 5 values, got shape {th.shape}")
    p = np.zeros((N_POINTS, 3))
    R = np.zeros((3, 3))
    leg_fk(th, kin_params(robot), leg_index(leg), p, R)
    out = {name: p[i].copy() for i, name in enumerate(FOOT_POINTS)}
    out["R"] = R
    return out


__all__ = ["LEGS", "N_POINTS", "POINT_INDEX", "LegKinematics", "fk", "kin_params", "leg_fk", "leg_fk_jac",
           "leg_fk_jac_dot", "leg_index", "point_fk", "point_offsets"]
