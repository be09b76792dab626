"""The standing pose: feet flat under the hips, torso upright, CoM over the mid-feet at a given height.

Method (dissertation 2.3.3 "Posture Setup": the nominal standing posture is designed with the leg IK): with the base
upright (``R_wb = I``), both mid-foot points at ``(x, -+hy, z)`` in the base frame (right, left: directly under the
hip-yaw joints) and the feet pointing forward (``x_dir = [1, 0, 0]``), find ``x`` and ``z`` such that the whole-body
CoM (pinocchio, config masses) lies above the mid-feet (``c_x = x``) at ``com_height`` above the soles
(``c_z - z = com_height``). Two equations in two unknowns, solved by Newton's method with finite-difference
derivatives; each evaluation is two IK solves and one CoM computation.

:func:`stand_metrics` reports the same quantities for any leg pose (used by ``bruce model check`` on the configured
``joints.stand``).
"""

from __future__ import annotations

from typing import TypedDict

import numpy as np

from bruce.config import RobotConfig
from bruce.model.ik import ik
from bruce.model.kinematics import fk


def _com_base(robot: RobotConfig, theta_r: np.ndarray, theta_l: np.ndarray) -> np.ndarray:
    import pinocchio as pin

    from bruce.model.pin_model import build_model

    m = build_model(robot)
    d = m.createData()
    q = pin.neutral(m)
    q[7:12] = theta_r
    q[12:17] = theta_l
    return np.array(pin.centerOfMass(m, d, q))


class StandMetrics(TypedDict):
    """What :func:`stand_metrics` returns (a plain dict, JSON-ready) [m, rad]."""

    com: list[float]
    mid_r: list[float]
    mid_l: list[float]
    com_height: float
    com_offset_x: float
    com_offset_y: float
    foot_tilt: float
    feet_width: float


def stand_metrics(robot: RobotConfig, theta_r, theta_l=None) -> StandMetrics:
    """CoM and feet of a leg pose with the base upright at the origin (base frame = world axes) [m, rad].

    Keys: ``com`` (3), ``mid_r``, ``mid_l`` (3), ``com_height`` (CoM above the mean sole height), ``com_offset_x``,
    ``com_offset_y`` (CoM minus the mid-feet midpoint), ``foot_tilt`` (largest angle between a sole normal and
    the base z axis, rad), ``feet_width`` (lateral distance of the mid-feet).
    """
    th_r = np.asarray(theta_r, dtype=float)
    th_l = th_r if theta_l is None else np.asarray(theta_l, dtype=float)
    fr, fl = fk(robot, "r", th_r), fk(robot, "l", th_l)
    c = _com_base(robot, th_r, th_l)
    mid = 0.5 * (fr["mid"] + fl["mid"])
    tilt = max(float(np.arccos(np.clip(f["R"][2, 2], -1.0, 1.0))) for f in (fr, fl))
    return {"com": c.tolist(), "mid_r": fr["mid"].tolist(), "mid_l": fl["mid"].tolist(),
            "com_height": float(c[2] - mid[2]), "com_offset_x": float(c[0] - mid[0]),
            "com_offset_y": float(c[1] - mid[1]), "foot_tilt": tilt,
            "feet_width": float(fl["mid"][1] - fr["mid"][1])}


def stand_com_height(robot: RobotConfig) -> float:
    """The robot's nominal standing CoM height above its soles [m]: the configured stand pose
    (``config/robot.toml [joints] stand``) through the model, computed here once for every user (the fall rules of
    the stack and of the simulator's ground truth). ``bruce model check`` holds it to the walking gait's
    ``com_height`` within 5 mm."""
    return stand_metrics(robot, robot.joints.stand)["com_height"]


def stand_pose(robot: RobotConfig, com_height: float, tol: float = 1e-9, max_iter: int = 30) -> np.ndarray:
    """DH angles (5, right leg; the left leg's are equal in DH angles by symmetry of the frames) of the standing pose
    described in the module docstring. Raises :class:`bruce.model.ik.IKError` if the height is unreachable."""
    hy = robot.kin.hy
    xdir = np.array([1.0, 0.0, 0.0])

    def legs(x: float, z: float) -> tuple[np.ndarray, np.ndarray]:
        return (ik(robot, "r", [x, -hy, z], xdir, "mid"), ik(robot, "l", [x, hy, z], xdir, "mid"))

    def resid(u: np.ndarray) -> np.ndarray:
        tr, tl = legs(u[0], u[1])
        c = _com_base(robot, tr, tl)
        return np.array([c[0] - u[0], c[2] - u[1] - com_height])

    u = np.array([robot.kin.hx, -(com_height + 0.05)])
    for _ in range(max_iter):
        f = resid(u)
        if np.abs(f).max() < tol:
            break
        h = 1e-6
        J = np.column_stack([(resid(u + h * e) - f) / h for e in np.eye(2)])
        u = u - np.linalg.solve(J, f)
    tr, tl = legs(u[0], u[1])
    if np.abs(tr - tl).max() > 1e-9:   # DH angles of mirrored legs coincide; keep one list in the config
        raise AssertionError(f"left/right stand angles differ: {tr} vs {tl}")
    return tr
