"""The kinematic tree of BRUCE as plain data, derived from :class:`bruce.config.RobotConfig`.

Every model (closed-form kinematics, pinocchio, MuJoCo) is generated from this structure, so none of them keeps a
hand-edited copy of the robot. Joint frames are the modified-DH frames of dissertation Table 2.4: each leg joint
rotates about the local z axis of its frame, and the placement of frame i in frame i-1 at theta_i = 0 is the
constant part of the individual transform ``^{i-1}T_i`` of eqs. 2.8-2.10.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bruce.config import LINK_NAMES, LinkInertia, RobotConfig
from bruce.enums import FOOT_POINTS, LEGS

CONTACT_POINTS = (("toe", "r"), ("heel", "r"), ("toe", "l"), ("heel", "l"))
"""The four contact points of the whole-body controller, in its force ordering."""


def rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


@dataclass(frozen=True)
class JointSpec:
    """One revolute leg joint: rotation about local z of its frame.

    ``R_parent``/``p_parent``: placement of the joint frame in the parent frame at zero angle.
    ``inertia``: mass properties of the link it moves, in the joint frame.
    """

    name: str          # e.g. "hip_pitch_r"
    leg: str           # "r" or "l"
    index: int         # 0..4 within the leg
    R_parent: np.ndarray
    p_parent: np.ndarray
    inertia: LinkInertia
    lower: float
    upper: float


@dataclass(frozen=True)
class FootPointSpec:
    """A point fixed in the ankle (theta_5) frame: ``p_5`` [m], with orientation ``R_5f`` of eq. 2.10."""

    name: str          # e.g. "toe_r"
    point: str
    leg: str
    p_5: np.ndarray
    R_5f: np.ndarray


R_5F = np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
"""Rotation part of ``^5T_f`` (eq. 2.10): foot frame in the ankle link frame."""


def foot_a6(robot: RobotConfig, point: str) -> float:
    """The a6 offset of eq. 2.10 for a foot point: +a_toe (toe), 0 (mid), -a_heel (heel)."""
    return {"toe": robot.kin.a_toe, "mid": 0.0, "heel": -robot.kin.a_heel}[point]


def leg_joints(robot: RobotConfig, leg: str) -> list[JointSpec]:
    """The five joints of one leg, hip yaw first, with their zero-angle placements (eqs. 2.8-2.10)."""
    k = robot.kin
    placements = [
        (np.eye(3), np.array([k.hx, k.hy_leg(leg), -k.hz])),      # ^bT_1
        (rot_x(-np.pi / 2), np.array([0.0, k.d2, 0.0])),          # ^1T_2: alpha_1 = -pi/2, d_2
        (rot_x(np.pi / 2), np.zeros(3)),                          # ^2T_3: alpha_2 = +pi/2
        (np.eye(3), np.array([k.a3, 0.0, 0.0])),                  # ^3T_4: a_3
        (np.eye(3), np.array([k.a4, 0.0, 0.0])),                  # ^4T_5: a_4
    ]
    lo, hi = robot.joints.lower, robot.joints.upper
    out = []
    for i, (name, (R, p)) in enumerate(zip(LINK_NAMES, placements)):
        # Exact zeros (cos(pi/2) = 6e-17) keep the generated models identical to the closed form.
        R = np.where(np.abs(R) < 1e-15, 0.0, R)
        out.append(JointSpec(f"{name}_{leg}", leg, i, R, p, robot.link(name, leg), float(lo[i]), float(hi[i])))
    return out


def foot_points(robot: RobotConfig, leg: str) -> list[FootPointSpec]:
    """Toe, mid, heel (on the sole, eq. 2.10) and ankle (frame 5 origin) of one leg, in the ankle link frame."""
    out = []
    for point in FOOT_POINTS:
        if point == "ankle":
            p = np.zeros(3)
        else:
            p = np.array([robot.kin.a5, foot_a6(robot, point), 0.0])
        out.append(FootPointSpec(f"{point}_{leg}", point, leg, p, R_5F.copy()))
    return out


def all_joints(robot: RobotConfig) -> list[JointSpec]:
    """All ten leg joints in the package's order (right leg first)."""
    return [j for leg in LEGS for j in leg_joints(robot, leg)]
