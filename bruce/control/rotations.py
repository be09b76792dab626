"""Small SO(3) helpers shared by the estimator and the whole-body controller (radians, right-handed)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin


def exp3(w: np.ndarray) -> np.ndarray:
    """Rotation matrix ``Exp(w)`` of a rotation vector ``w`` (3)."""
    return pin.exp3(np.asarray(w, dtype=float))


def log3(R: np.ndarray) -> np.ndarray:
    """Rotation vector ``Log(R)`` (3), angle in [0, pi]."""
    return pin.log3(np.asarray(R, dtype=float))


def quat_xyzw(R: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Unit quaternion ``(x, y, z, w)`` of a rotation matrix (w >= 0)."""
    q = np.empty(4) if out is None else out
    t = R[0, 0] + R[1, 1] + R[2, 2]
    if t > 0.0:
        s = 2.0 * np.sqrt(t + 1.0)
        q[3] = 0.25 * s
        q[0] = (R[2, 1] - R[1, 2]) / s
        q[1] = (R[0, 2] - R[2, 0]) / s
        q[2] = (R[1, 0] - R[0, 1]) / s
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q[3] = (R[2, 1] - R[1, 2]) / s
        q[0] = 0.25 * s
        q[1] = (R[0, 1] + R[1, 0]) / s
        q[2] = (R[0, 2] + R[2, 0]) / s
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q[3] = (R[0, 2] - R[2, 0]) / s
        q[0] = (R[0, 1] + R[1, 0]) / s
        q[1] = 0.25 * s
        q[2] = (R[1, 2] + R[2, 1]) / s
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q[3] = (R[1, 0] - R[0, 1]) / s
        q[0] = (R[0, 2] + R[2, 0]) / s
        q[1] = (R[1, 2] + R[2, 1]) / s
        q[2] = 0.25 * s
    if q[3] < 0.0:
        q *= -1.0
    q /= np.sqrt(q @ q)
    return q


def rot_z(yaw: float) -> np.ndarray:
    """Rotation about world z by ``yaw``."""
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(pitch: float) -> np.ndarray:
    """Rotation about y by ``pitch``."""
    c, s = np.cos(pitch), np.sin(pitch)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_x(roll: float) -> np.ndarray:
    """Rotation about x by ``roll``."""
    c, s = np.cos(roll), np.sin(roll)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def yaw_of(R: np.ndarray) -> float:
    """Heading angle of a rotation matrix (``atan2(R[1,0], R[0,0])``)."""
    return float(np.arctan2(R[1, 0], R[0, 0]))


def tilt_correction(R: np.ndarray, f_b: np.ndarray, alpha: float) -> np.ndarray:
    """Dissertation eqs. 4.9-4.15 for a specific-force measurement ``f_b`` (accelerometer, base frame; at rest it
    reads ``+g`` along world up): the rotation ``Exp(alpha * dphi * n)`` (world frame) that turns ``R f_b`` a
    fraction ``alpha`` of the way toward world +z. Returns identity when ``f_b`` is (near) zero."""
    g = R @ f_b
    ng = np.sqrt(g @ g)
    if not np.isfinite(ng) or ng < 1e-6 or alpha <= 0.0:
        return np.eye(3)
    # axis n = (g x z)/|g x z|, angle dphi = acos(g.z/|g|)
    axis = np.array([g[1], -g[0], 0.0])
    s = np.sqrt(axis @ axis)
    c = g[2]
    if s < 1e-12 * ng:
        return np.eye(3) if c > 0 else exp3(np.array([alpha * np.pi, 0.0, 0.0]))
    dphi = np.arctan2(s, c)
    return exp3(axis * (alpha * dphi / s))
