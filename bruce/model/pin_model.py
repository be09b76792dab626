"""The pinocchio model of BRUCE, generated from :mod:`bruce.model.structure`.

Configuration ``q`` (17): ``[p_wb (3), quat_wb (x, y, z, w), theta_r (5), theta_l (5)]``; velocity ``v`` (16):
``[v_b (3, base frame), w_bb (3, base frame), thetadot_r (5), thetadot_l (5)]`` (pinocchio free-flyer, LOCAL).
Frames named ``toe_r``, ``mid_r``, ``heel_r``, ``ankle_r`` (and ``_l``) are attached to the ankle links, ``imu``
to the base.

Arms (issue 25, ``[arms]`` of ``config/robot.toml``): :func:`build_full_model` adds the six arm joints after the legs
(``q`` 23, ``v`` 22: ``[..., theta_arm (6)]``, right arm first) on the torso of :func:`bruce.model.arms.torso_inertia`.
:func:`build_model` is the controllers' model: with ``arms.model = "bodies"`` it is the full model with the arms
locked at ``arms.hold`` (position-controlled known motion: their mass and inertia at the held posture enter every
model term, their joints are not in ``q``/``v``), otherwise the lumped model; either way ``NQ`` 17 and ``NV`` 16.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from bruce.config import RobotConfig
from bruce.enums import LEGS
from bruce.model.arms import N_ARM_JOINTS, arm_links_in_base, composite, load_arms, torso_inertia
from bruce.model.structure import foot_points, leg_joints

NQ = 17
NV = 16
NQ_FULL = NQ + N_ARM_JOINTS
NV_FULL = NV + N_ARM_JOINTS


def _pin_inertia(li) -> pin.Inertia:
    return pin.Inertia(float(li.mass), np.asarray(li.com, float), np.asarray(li.inertia, float))


def build_model(robot: RobotConfig) -> pin.Model:
    """Free-flyer base + 10 revolute leg joints (DH angles), link inertias about their COM, joint armature
    (reflected rotor inertia, config ``actuators.joint_armature``), foot frames. With ``arms.model = "bodies"``:
    :func:`build_full_model` with the arm joints locked at ``arms.hold`` (same ``q``/``v`` layout)."""
    if robot.arms and load_arms(robot).bodies:
        return locked_arms_model(robot)
    return _legs_model(robot, robot.body)


def build_full_model(robot: RobotConfig) -> pin.Model:
    """The 16-joint model: :func:`build_model`'s legs on the torso of :func:`bruce.model.arms.torso_inertia`, plus
    the six arm joints (``shoulder_pitch_r`` ... ``elbow_l``, revolute about local z, no armature: the Dynamixels'
    reflected inertia is not in the robot data) after the legs, whatever ``arms.model`` says."""
    arms = load_arms(robot)
    model = _legs_model(robot, torso_inertia(robot, arms))
    ids = {}
    for js in arms.joints:
        parent = 1 if js.index == 0 else ids[js.index - 1]
        jid = model.addJoint(parent, pin.JointModelRZ(), pin.SE3(js.R_parent, js.p_parent), js.name,
                             np.array([arms.servo.stall_torque]), np.array([arms.servo.no_load_speed]),
                             np.array([js.lower]), np.array([js.upper]))
        model.appendBodyToJoint(jid, _pin_inertia(js.inertia), pin.SE3.Identity())
        model.addJointFrame(jid)   # pinocchio's buildReducedModel locks a joint through its joint frame
        ids[js.index] = jid
    return model


def locked_arms_model(robot: RobotConfig, q_arms: np.ndarray | None = None) -> pin.Model:
    """:func:`build_full_model` with the arm joints locked at ``q_arms`` (6 rad, default ``arms.hold``): the arm
    links become part of the base body; ``q`` 17 / ``v`` 16 as :func:`build_model`; the leg armature kept."""
    arms = load_arms(robot)
    full = build_full_model(robot)
    q_ref = pin.neutral(full)
    q_ref[NQ:] = arms.hold if q_arms is None else np.asarray(q_arms, float)
    locked = [full.getJointId(js.name) for js in arms.joints]
    model = pin.buildReducedModel(full, locked, q_ref)
    model.name = robot.name
    model.armature[6:] = np.tile(robot.actuators.joint_armature, 2)
    return model


def set_arm_posture(model: pin.Model, robot: RobotConfig, q_arms: np.ndarray) -> None:
    """Move the locked arms of ``model`` (:func:`locked_arms_model` / :func:`build_model` with arm bodies) to
    ``q_arms`` (6 rad) in place: the base body's inertia becomes torso + arms at ``q_arms`` (about 50 us, no
    rebuild), as :func:`locked_arms_model` would build it. Quasi-static: the arms' own velocity is not in the
    model. For a controller that follows the measured arm posture (issue 25; not wired into the stack yet)."""
    arms = load_arms(robot)
    whole = composite([torso_inertia(robot, arms), *arm_links_in_base(arms, np.asarray(q_arms, float))])
    model.inertias[1] = _pin_inertia(whole)


def _legs_model(robot: RobotConfig, base_inertia) -> pin.Model:
    model = pin.Model()
    model.name = robot.name
    base = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    model.appendBodyToJoint(base, _pin_inertia(base_inertia), pin.SE3.Identity())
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
