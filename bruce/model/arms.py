"""The arms of BRUCE (issue 25) as plain data: joints, link inertias, servo constants, and the corrected torso.

Parsed from the ``[arms]`` table of ``config/robot.toml`` (see the file for every number's source). Six revolute
joints, right arm first, per arm: shoulder pitch, shoulder roll, elbow (DXL IDs 11-13 right, 14-16 left). Each joint
rotates about the local z axis of its frame; the placement of a joint frame in its parent's (the base frame for the
shoulder pitch, the previous arm joint's frame otherwise) at zero angle is the URDF joint origin.

The lumped body (``[links.body]``, the vendor's controller model) contains the arms. With ``model = "bodies"`` the
models carry the torso alone, :func:`torso_inertia`: the lumped body minus the arms at ``lumped_at``, so that the
torso plus the arms at ``lumped_at`` has exactly the lumped body's mass, COM and inertia (:func:`composite`).
Frames: base frame b (package docstring); units SI.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bruce.config import LinkInertia, RobotConfig, check_keys, number
from bruce.errors import ConfigError
from bruce.model.structure import JointSpec

ARM_SIDES = ("r", "l")
"""Arm suffixes, right first (as the legs)."""

ARM_JOINT_NAMES = ("shoulder_pitch", "shoulder_roll", "elbow")
"""Per-arm joint names in joint order (the link a joint moves carries the joint's name)."""

N_ARM_JOINTS = 6
"""Both arms: right 0-2 (DXL 11-13), left 3-5 (DXL 14-16)."""

ARM_MODELS = ("lumped", "bodies")

_KEYS = ("model", "names", "shoulder_xyz", "shoulder_rpy_r", "shoulder_rpy_l", "roll_xyz", "roll_rpy", "elbow_xyz",
         "elbow_rpy_r", "elbow_rpy_l", "lower_r", "upper_r", "lower_l", "upper_l", "hold", "lumped_at", "servo",
         "links")
_SERVO_KEYS = ("stall_torque", "stall_current", "no_load_speed", "pwm_limit", "kpp_divisor")


def rpy_matrix(rpy: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw rotation ``Rz(y) Ry(p) Rx(r)``, with exact zeros where cos(pi/2) leaves 6e-17 (so the
    generated models agree exactly on the zero entries)."""
    r, p, y = (float(a) for a in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    Ry = np.array([[cp, 0.0, sp], [0.0, 1.0, 0.0], [-sp, 0.0, cp]])
    Rz = np.array([[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]])
    R = Rz @ Ry @ Rx
    return np.where(np.abs(R) < 1e-15, 0.0, R)


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class ServoParams:
    """Dynamixel motor constants of ``[arms.servo]`` (XM430-W210 assumed)."""

    stall_torque: float    # N m at full PWM
    stall_current: float   # A
    no_load_speed: float   # rad/s at full PWM
    pwm_limit: float       # PWM units at 100 % duty
    kpp_divisor: float     # KPP = Position P Gain / kpp_divisor

    @property
    def torque_constant(self) -> float:
        """N m/A (stall torque / stall current)."""
        return self.stall_torque / self.stall_current

    @property
    def back_emf_damping(self) -> float:
        """N m s/rad: the motor's torque drop per joint speed at a fixed PWM (stall torque / no-load speed)."""
        return self.stall_torque / self.no_load_speed


@dataclass(frozen=True)
class ArmsConfig:
    """The parsed ``[arms]`` table."""

    model: str                          # "lumped" | "bodies"
    joints: tuple[JointSpec, ...]    # 6, right arm first (``leg`` = the arm's side, ``index`` 0..2 within it)
    hold: np.ndarray                    # (6,) rad
    lumped_at: np.ndarray               # (6,) rad
    servo: ServoParams

    @property
    def bodies(self) -> bool:
        return self.model == "bodies"

    @property
    def lower(self) -> np.ndarray:
        return np.array([j.lower for j in self.joints])

    @property
    def upper(self) -> np.ndarray:
        return np.array([j.upper for j in self.joints])

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def mass(self) -> float:
        return float(sum(j.inertia.mass for j in self.joints))


def _vec(d: dict[str, Any], key: str, n: int, where: str) -> np.ndarray:
    if key not in d:
        raise ConfigError(f"{where}: missing key '{key}'")
    raw = d[key]
    ok = isinstance(raw, list) and len(raw) == n and all(
        isinstance(x, (int, float)) and not isinstance(x, bool) for x in raw)
    v = np.asarray(raw, dtype=float) if ok else np.zeros(0)
    if not ok or not np.all(np.isfinite(v)):
        raise ConfigError(f"{where}.{key}: expected {n} finite numbers, got {raw!r}"[:160])
    return v


def _link(d: Any, where: str) -> LinkInertia:
    check_keys(d, ("mass", "com", "inertia"), where)
    m = float(number(d, "mass", where, lo=0.0, lo_open=True, hi=10.0, unit="kg"))
    com = _vec(d, "com", 3, where)
    ixx, iyy, izz, ixy, ixz, iyz = _vec(d, "inertia", 6, where)
    inertia = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if np.abs(com).max() > 2.0 or np.abs(inertia).max() > 1.0 or np.linalg.eigvalsh(inertia).min() <= 0:
        raise ConfigError(f"{where}: COM beyond 2 m, an inertia entry beyond 1 kg m^2, or not positive definite")
    return LinkInertia(m, com, inertia)


def load_arms(robot: RobotConfig) -> ArmsConfig:
    """Parse and validate ``robot.arms`` (every key required, unknown keys refused: ConfigError, one line). A robot
    file without an ``[arms]`` table has lumped arms and no arm joints."""
    d = robot.arms
    if not d:
        raise ConfigError(f"{robot.source or 'robot.toml'}: no [arms] table")
    check_keys(d, _KEYS, "arms")
    missing = [k for k in _KEYS if k not in d]
    if missing:
        raise ConfigError(f"arms: missing key '{missing[0]}'")
    model = d["model"]
    if model not in ARM_MODELS:
        raise ConfigError(f"arms.model: {model!r} is not one of {', '.join(ARM_MODELS)}")
    if list(d["names"]) != list(ARM_JOINT_NAMES):
        raise ConfigError(f"arms.names: expected {list(ARM_JOINT_NAMES)} (the joint order), got {d['names']!r}")
    s = check_keys(d["servo"], _SERVO_KEYS, "arms.servo")
    servo = ServoParams(*(float(number(s, k, "arms.servo", lo=0.0, lo_open=True)) for k in _SERVO_KEYS))
    links = check_keys(d["links"], tuple(f"{n}_{side}" for side in ARM_SIDES for n in ARM_JOINT_NAMES), "arms.links")
    joints = []
    for side in ARM_SIDES:
        sign = -1.0 if side == "r" else 1.0
        sh = _vec(d, "shoulder_xyz", 3, "arms") * np.array([1.0, sign, 1.0])
        el = _vec(d, "elbow_xyz", 3, "arms") * np.array([1.0, sign, 1.0])
        placements = [(rpy_matrix(_vec(d, f"shoulder_rpy_{side}", 3, "arms")), sh),
                      (rpy_matrix(_vec(d, "roll_rpy", 3, "arms")), _vec(d, "roll_xyz", 3, "arms")),
                      (rpy_matrix(_vec(d, f"elbow_rpy_{side}", 3, "arms")), el)]
        lo, hi = _vec(d, f"lower_{side}", 3, "arms"), _vec(d, f"upper_{side}", 3, "arms")
        if np.any(lo >= hi):
            raise ConfigError(f"arms.lower_{side}: every lower limit must be below its upper limit")
        for i, (name, (R, p)) in enumerate(zip(ARM_JOINT_NAMES, placements)):
            key = f"{name}_{side}"
            if key not in links:
                raise ConfigError(f"arms.links: missing table '{key}'")
            joints.append(JointSpec(key, side, i, R, p, _link(links[key], f"arms.links.{key}"),
                                       float(lo[i]), float(hi[i])))
    hold, lumped_at = _vec(d, "hold", N_ARM_JOINTS, "arms"), _vec(d, "lumped_at", N_ARM_JOINTS, "arms")
    lower, upper = np.array([j.lower for j in joints]), np.array([j.upper for j in joints])
    for key, q in (("hold", hold), ("lumped_at", lumped_at)):
        if np.any(q < lower) or np.any(q > upper):
            raise ConfigError(f"arms.{key}: outside the joint limits: {q.tolist()}")
    return ArmsConfig(model, tuple(joints), hold, lumped_at, servo)


def arms_model(robot: RobotConfig) -> str:
    """``"lumped"`` or ``"bodies"`` (``"lumped"`` for a robot file without an ``[arms]`` table)."""
    return load_arms(robot).model if robot.arms else "lumped"


def arm_frames(arms: ArmsConfig, q: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Closed-form arm kinematics: ``(R_bj, p_bj)`` of each arm joint frame (rotated by its angle, i.e. the frame of
    the link it moves) in the base frame, at arm angles ``q`` (6, rad)."""
    out: list[tuple[np.ndarray, np.ndarray]] = []
    for k, js in enumerate(arms.joints):
        R0, p0 = (np.eye(3), np.zeros(3)) if js.index == 0 else out[k - 1]
        out.append((R0 @ js.R_parent @ rot_z(float(q[k])), p0 + R0 @ js.p_parent))
    return out


def _shift(d: np.ndarray) -> np.ndarray:
    """Parallel-axis term per unit mass for a COM offset ``d``: ``(d.d) I - d d^T``."""
    return float(d @ d) * np.eye(3) - np.outer(d, d)


def composite(parts: list[LinkInertia]) -> LinkInertia:
    """Mass, COM and inertia about the COM of rigid bodies all expressed in one frame."""
    m = sum(p.mass for p in parts)
    c = sum(p.mass * p.com for p in parts) / m
    inertia = sum(p.inertia + p.mass * _shift(p.com - c) for p in parts)
    return LinkInertia(float(m), np.asarray(c), np.asarray(inertia))


def arm_links_in_base(arms: ArmsConfig, q: np.ndarray) -> list[LinkInertia]:
    """The six arm links' mass properties expressed in the base frame at arm angles ``q``."""
    out = []
    for js, (R, p) in zip(arms.joints, arm_frames(arms, q)):
        li = js.inertia
        out.append(LinkInertia(li.mass, p + R @ li.com, R @ li.inertia @ R.T))
    return out


def torso_inertia(robot: RobotConfig, arms: ArmsConfig) -> LinkInertia:
    """The torso without the arms: ``links.body`` (which contains them) minus the arms at ``arms.lumped_at``, so
    ``composite([torso] + arms at lumped_at) == links.body`` (mass, COM, inertia about the COM; base frame)."""
    body = robot.body
    arm = composite(arm_links_in_base(arms, arms.lumped_at))
    m = body.mass - arm.mass
    if m <= 0:
        raise ConfigError(f"arms: the arms ({arm.mass:.4f} kg) outweigh links.body ({body.mass:.4f} kg)")
    c = (body.mass * body.com - arm.mass * arm.com) / m
    inertia = body.inertia + body.mass * _shift(body.com - c) - arm.inertia - arm.mass * _shift(arm.com - c)
    inertia = 0.5 * (inertia + inertia.T)
    if np.linalg.eigvalsh(inertia).min() <= 0:
        raise ConfigError("arms: links.body minus the arms at lumped_at has an inertia that is not positive definite")
    return LinkInertia(float(m), c, inertia)
