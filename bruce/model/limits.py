"""Joint limits of one leg in DH angles, including the knee-dependent ankle range (dissertation Table 2.3).

The constant limits ``joints.lower/upper`` of ``config/robot.toml`` bound each DH angle. Table 2.3 further narrows the
ankle range as the knee bends (the ankle linkage). It is given in the dissertation's physical convention (knee angle
positive when the knee flexes; ankle 0 with the foot perpendicular to the tibia). The conversion to DH angles is

    theta_4 = -knee,        theta_5 = -ankle,

theta_4 = -knee is stated with Table 2.3 / eq. 2.114 (the knee flexes with theta_4 < 0). The ankle sign is our
reading, not stated in the text: with theta_5 = -ankle the varying bound becomes ``theta_4 + theta_5 >= -(knee +
ankle_max)`` which is nearly constant (-80..-88 deg for knee 30..120 deg): a stop on the linkage angle relative to
the thigh, which is what a thigh-mounted ankle drive (eq. 2.114: phi_5 = theta_4 + theta_5) would have. With the
opposite sign no bound is constant, the configured stance pose would be out of range and a flat-foot squat impossible
at any knee angle above ~60 deg ("it still meets the needs ... squatting", section 2.2.4). Between table rows the range
is interpolated linearly; outside the table (knee < -30 or > 120 deg) the end rows are held. The ankle range used is
the intersection of this table with the constant ankle limits.

:func:`limit_params` packs everything into one float array for the numba kernels (:func:`violation`,
:func:`ankle_range`, :func:`clamp_into`); :class:`LegLimits` is the Python view (check, clamp, messages).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from bruce.config import RobotConfig

JOINT_NAMES = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle")
ANKLE_KNEE = 5
"""Code returned by :func:`violation` when the ankle is outside its knee-dependent range."""


def limit_params(robot: RobotConfig) -> np.ndarray:
    """Packed limits: ``[lower (5), upper (5), n, theta4 knots (n, ascending), theta5 min (n), theta5 max (n)]``."""
    j = robot.joints
    knee_t4 = -np.deg2rad(j.ankle_knee_deg)
    t5_min = -np.deg2rad(j.ankle_max_deg)
    t5_max = -np.deg2rad(j.ankle_min_deg)
    order = np.argsort(knee_t4)
    n = len(order)
    return np.ascontiguousarray(np.concatenate([j.lower, j.upper, [float(n)], knee_t4[order], t5_min[order],
                                                t5_max[order]]), dtype=np.float64)


@njit(cache=True)
def ankle_range(theta4: float, lim: np.ndarray) -> tuple[float, float]:
    """``(min, max)`` of theta_5 [rad] at knee angle ``theta4``: Table 2.3 intersected with the constant limits."""
    n = int(lim[10])
    kn = lim[11:11 + n]
    lo_t = lim[11 + n:11 + 2 * n]
    hi_t = lim[11 + 2 * n:11 + 3 * n]
    if theta4 <= kn[0]:
        lo, hi = lo_t[0], hi_t[0]
    elif theta4 >= kn[n - 1]:
        lo, hi = lo_t[n - 1], hi_t[n - 1]
    else:
        k = 0
        while kn[k + 1] < theta4:
            k += 1
        w = (theta4 - kn[k]) / (kn[k + 1] - kn[k])
        lo = lo_t[k] + w * (lo_t[k + 1] - lo_t[k])
        hi = hi_t[k] + w * (hi_t[k + 1] - hi_t[k])
    return max(lo, lim[4]), min(hi, lim[9])


@njit(cache=True)
def violation(theta: np.ndarray, lim: np.ndarray, tol: float) -> int:
    """-1 if ``theta`` (5) is within limits (with tolerance ``tol`` rad), else the first offending joint index
    (0..4), or :data:`ANKLE_KNEE` (5) when only the knee-dependent ankle range is violated."""
    for i in range(5):
        if not (theta[i] >= lim[i] - tol and theta[i] <= lim[5 + i] + tol):
            return i
    lo, hi = ankle_range(theta[3], lim)
    if theta[4] < lo - tol or theta[4] > hi + tol:
        return ANKLE_KNEE
    return -1


@njit(cache=True)
def clamp_into(theta: np.ndarray, lim: np.ndarray, out: np.ndarray) -> None:
    """``out`` = ``theta`` clamped to the limits: joints 1-4 to their constant range, then the ankle to its range at
    the clamped knee angle."""
    for i in range(4):
        out[i] = min(max(theta[i], lim[i]), lim[5 + i])
    lo, hi = ankle_range(out[3], lim)
    out[4] = min(max(theta[4], lo), hi)


@dataclass(frozen=True)
class LegLimits:
    """Joint limits of one leg (the same in DH angles for both legs) with a packed copy for the kernels."""

    lim: np.ndarray

    @classmethod
    def from_robot(cls, robot: RobotConfig) -> "LegLimits":
        return cls(limit_params(robot))

    @property
    def lower(self) -> np.ndarray:
        return self.lim[0:5].copy()

    @property
    def upper(self) -> np.ndarray:
        return self.lim[5:10].copy()

    def ankle_range(self, theta4: float) -> tuple[float, float]:
        """theta_5 range [rad] at knee angle ``theta4`` [rad]."""
        return ankle_range(float(theta4), self.lim)

    def violations(self, theta, tol: float = 1e-9) -> list[str]:
        """Human-readable list of limit violations of ``theta`` (empty if within limits)."""
        th = np.asarray(theta, dtype=float)
        out = []
        for i, name in enumerate(JOINT_NAMES):
            if not (self.lim[i] - tol <= th[i] <= self.lim[5 + i] + tol):
                out.append(f"{name} {th[i]:.4f} rad outside [{self.lim[i]:.4f}, {self.lim[5 + i]:.4f}]")
        if not out:
            lo, hi = self.ankle_range(th[3])
            if not (lo - tol <= th[4] <= hi + tol):
                out.append(f"ankle {th[4]:.4f} rad outside [{lo:.4f}, {hi:.4f}] allowed at knee {th[3]:.4f} rad "
                           "(Table 2.3)")
        return out

    def within(self, theta, tol: float = 1e-9) -> bool:
        return violation(np.ascontiguousarray(theta, dtype=np.float64), self.lim, tol) < 0

    def clamp(self, theta) -> np.ndarray:
        """A clamped copy of ``theta`` (see :func:`clamp_into`)."""
        out = np.empty(5)
        clamp_into(np.ascontiguousarray(theta, dtype=np.float64), self.lim, out)
        return out


def check_leg(robot: RobotConfig, theta, tol: float = 1e-9) -> list[str]:
    """Violations of one leg configuration ``theta`` (5 DH angles); empty if valid."""
    return LegLimits.from_robot(robot).violations(theta, tol)


def clamp_leg(robot: RobotConfig, theta) -> np.ndarray:
    """``theta`` clamped into the leg's joint limits (constant ones, then the knee-dependent ankle range)."""
    return LegLimits.from_robot(robot).clamp(theta)
