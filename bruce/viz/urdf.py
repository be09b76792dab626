"""URDF of BRUCE generated from config/robot.toml (for Foxglove), with the simulator's primitives as visuals.

Links: ``base`` and one link per leg joint, named like the joints (``hip_yaw_r`` ... ``ankle_l``): the link frame is
the DH frame of that joint after its rotation, exactly pinocchio's joint frame (:mod:`bruce.viz.geometry`); then one
link per arm joint (``shoulder_pitch_r``, ``shoulder_roll_r``, ``elbow_r``, then the left arm), the vendor URDF's
joint origins of ``config/robot.toml [arms]``, whatever ``[arms] model`` says (issue 25: a lumped model shows them at
the held posture). Joints are ``revolute`` about their local z axis, named ``<link>_joint`` (URDF forbids a joint and
link sharing a name in some tools), with the config's limits (arms: ``[arms]`` limits, the servo's stall torque and
no-load speed). URDF has no capsule, so a capsule is drawn as a cylinder and two spheres.
No inertias: this URDF is for display only (the dynamics live in pinocchio/MuJoCo built from the same config).
"""

from __future__ import annotations

from xml.sax.saxutils import escape

import numpy as np

from bruce.config import RobotConfig
from bruce.model.arms import load_arms
from bruce.viz.geometry import Primitive, RobotPoser

URDF_PATH = "robot.urdf"
"""Asset path served by ``bruce foxglove`` (``package://bruce/robot.urdf``)."""


def rpy(R: np.ndarray) -> tuple[float, float, float]:
    """URDF roll, pitch, yaw (R = Rz(yaw) Ry(pitch) Rx(roll)) of a rotation matrix."""
    R = np.asarray(R, float)
    pitch = float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0)))
    if abs(R[2, 0]) < 1 - 1e-12:
        roll = float(np.arctan2(R[2, 1], R[2, 2]))
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = float(np.arctan2(-R[0, 1], R[1, 1]))
    return roll, pitch, yaw


def _origin(p: np.ndarray, R: np.ndarray) -> str:
    r = rpy(R)
    return (f'<origin xyz="{p[0]:.9g} {p[1]:.9g} {p[2]:.9g}" '
            f'rpy="{r[0]:.9g} {r[1]:.9g} {r[2]:.9g}"/>')


def _material(pr: Primitive) -> str:
    c = pr.rgba
    return f'<material name="{pr.name}_mat"><color rgba="{c[0]:.4g} {c[1]:.4g} {c[2]:.4g} {c[3]:.4g}"/></material>'


def _visuals(pr: Primitive) -> list[str]:
    if pr.kind == "box":
        s = 2 * np.asarray(pr.size)
        return [f'<visual name="{pr.name}">{_origin(pr.p, pr.R)}<geometry><box size="{s[0]:.9g} {s[1]:.9g} '
                f'{s[2]:.9g}"/></geometry>{_material(pr)}</visual>']
    r, h = pr.size
    out = [f'<visual name="{pr.name}">{_origin(pr.p, pr.R)}<geometry><cylinder radius="{r:.9g}" '
           f'length="{2 * h:.9g}"/></geometry>{_material(pr)}</visual>']
    for k, sgn in enumerate((1.0, -1.0)):
        p = pr.p + pr.R[:, 2] * sgn * h
        out.append(f'<visual name="{pr.name}_cap{k}">{_origin(p, pr.R)}<geometry><sphere radius="{r:.9g}"/>'
                   f'</geometry>{_material(pr)}</visual>')
    return out


def build_urdf(robot: RobotConfig, poser: RobotPoser | None = None) -> str:
    """URDF XML text of the robot (display model: links, revolute joints with limits, primitive visuals)."""
    poser = poser or RobotPoser(robot)
    lower = np.tile(robot.joints.lower, 2) if np.size(robot.joints.lower) == 5 else np.asarray(robot.joints.lower)
    upper = np.tile(robot.joints.upper, 2) if np.size(robot.joints.upper) == 5 else np.asarray(robot.joints.upper)
    effort = np.full(len(lower), float(robot.actuators.torque_max))
    velocity = np.full(len(lower), 100.0)
    if robot.arms:
        arms = load_arms(robot)
        lower, upper = np.r_[lower, arms.lower], np.r_[upper, arms.upper]
        effort = np.r_[effort, np.full(len(arms.joints), arms.servo.stall_torque)]
        velocity = np.r_[velocity, np.full(len(arms.joints), arms.servo.no_load_speed)]
    parts = [f'<?xml version="1.0"?>', f'<robot name="{escape(robot.name)}">']
    for ln in poser.links:
        vis = [v for pr in poser.primitives if pr.link == ln.name for v in _visuals(pr)]
        parts.append(f'<link name="{ln.name}">' + "".join(vis) + "</link>")
    for ln in poser.links:
        if ln.parent is None:
            continue
        i = ln.q_index
        parts.append(f'<joint name="{ln.name}_joint" type="revolute"><parent link="{ln.parent}"/>'
                     f'<child link="{ln.name}"/>{_origin(ln.p, ln.R)}<axis xyz="0 0 1"/>'
                     f'<limit lower="{float(lower[i]):.9g}" upper="{float(upper[i]):.9g}" '
                     f'effort="{float(effort[i]):.9g}" velocity="{float(velocity[i]):.9g}"/></joint>')
    parts.append("</robot>")
    return "\n".join(parts) + "\n"
