"""The pinocchio model of BRUCE, generated from :mod:`bruce.model.structure`.

Configuration ``q`` (17): ``[p_wb (3), quat_wb (x, y, z, w), theta_r (5), theta_l (5)]``; velocity ``v`` (16):
``[v_b (3, base frame), w_bb (3, base frame), thetadot_r (5), thetadot_l (5)]`` (pinocchio free-flyer, LOCAL).
Frames named ``toe_r``, ``mid_r``, ``heel_r``, ``ankle_r`` (and ``_l``) are attached to the ankle links, ``imu``
to the base.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from bruce.config import LEGS, RobotConfig
from bruce.model.structure import foot_points, leg_joints

NQ = 17
NV = 16


def _pin_inertia(li) -> pin.Inertia:
    return pin.Inertia(float(li.mass), np.asarray(li.com, float), np.asarray(li.inertia, float))


def build_model(robot: RobotConfig) -> pin.Model:
    """Free-flyer base + 10 revolute leg joints (DH angles), link inertias about their COM, joint armature
    (reflected rotor inertia, config ``actuators.joint_armature``), foot frames."""
    model = pin.Model()
    model.name = robot.name
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(base, _pin_inertia(robot.body), pin.SE3.Identity())
    model.addBodyFrame("base", base, pin.SE3.Identity(), 0)
    model.addFrame(pin.Frame("imu", base, 0, pin.SE3(np.eye(3), np.asarray(robot.imu_position, float)),
                             pin.FrameType.OP_FRAME))
    for leg in LEGS:
        parent = base
        for js in leg_joints(robot, leg):
            jid = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(js.R_parent, js.p_parent), js.name,
                                 np.array([robot.actuators.torque_max]), np.array([1e3]),
                                 np.array([js.lower]), np.array([js.upper]))
            model.appendBodyToJoint(jid, _pin_inertia(js.inertia), pin.SE3.Identity())
            parent = jid
        for fp in foot_points(robot, leg):
            model.addFrame(pin.Frame(fp.name, parent, 0, pin.SE3(fp.R_5f, fp.p_5), pin.FrameType.OP_FRAME))
    model.armature[6:] = np.tile(robot.actuators.joint_armature, 2)
    return model


def neutral_q(robot: RobotConfig, base_height: float = 0.0, pose: str = "stand") -> np.ndarray:
    """A configuration with identity base orientation at ``(0, 0, base_height)`` and both legs in ``pose``
    (``"stand"`` or ``"straight"`` from the config)."""
    legs = robot.joints.stand if pose == "stand" else robot.joints.straight
    q = np.zeros(NQ)
    q[2] = base_height
    q[6] = 1.0
    q[7:12] = legs
    q[12:17] = legs
    return q
