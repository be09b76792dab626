"""BRUCE's visual geometry for the web view and Foxglove: the simulator's own primitives, posed by pinocchio FK.

The primitives are read from the generated MJCF (:func:`bruce.model.mjcf.build_mujoco_model`, itself built from
config/robot.toml): the torso box, thigh/shank capsules, the sole boxes and the toe/heel contact capsules, and the
upper-arm and forearm capsules. Each is attached to a *link*: the frame of a pinocchio joint of
:func:`bruce.model.pin_model.build_model` (``base`` for the free-flyer, else the joint's name, e.g. ``knee_r``), or
an arm joint of :mod:`bruce.model.arms` (``shoulder_pitch_r`` ... ``elbow_l``). A MuJoCo body frame equals the frame
of the pinocchio joint of the same name (both are the DH frame after the joint's rotation), so a geom's MuJoCo pose
in its body is its pose in that link; ``tests/viz/test_view.py`` checks the two models agree.

The arms (issue 25) are always drawn, whatever ``[arms] model`` says: at the angles of the ``arms`` segment when the
viewer has one (simulated arm bodies, the hardware's Dynamixels), else at the configured held posture
``arms.hold``, which is also where the lumped model (``model = "lumped"``) takes the arms to be (``lumped_at``).
The joint vector of a pose is the 10 leg DH angles (right leg first) followed by the 6 arm angles (right arm first,
shoulder pitch, shoulder roll, elbow; the ``arms`` segment's order).

Poses are ``(p, R)``: position [m] and rotation matrix (columns: the child's axes) in the parent frame (world for
:meth:`RobotPoser.link_poses`). Capsules and cylinders lie along their local z axis, boxes are given by half sizes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bruce.config import RobotConfig
from bruce.model.arms import load_arms
from bruce.model.mjcf import build_mujoco_model
BASE_LINK = "base"
N_LEG = 10
"""Leg joints: ``q_index`` 0..9 of a link; the arm joints follow (10..15)."""


@dataclass(frozen=True)
class Primitive:
    """One visual primitive. ``kind``: ``box`` (``size`` = half extents x, y, z) or ``capsule`` (``size`` =
    radius, half length of the cylindrical part along local z). ``p``, ``R``: pose in ``link`` [m]. ``rgba`` 0..1."""

    name: str
    kind: str
    link: str
    size: tuple[float, ...]
    p: np.ndarray
    R: np.ndarray
    rgba: tuple[float, float, float, float]


@dataclass(frozen=True)
class Link:
    """A link of the kinematic tree: ``parent`` link (None for the base), fixed placement ``p``, ``R`` of its joint
    frame in the parent link at zero joint angle, then a rotation by the joint angle about the local z axis."""

    name: str
    parent: str | None
    p: np.ndarray
    R: np.ndarray
    q_index: int  # index of the joint angle: 0..9 the leg DH angles, 10..15 the arm angles (-1 for the base)


def _link_of(body: str) -> str:
    return BASE_LINK if body == "base" else body


def primitives(robot: RobotConfig) -> list[Primitive]:
    """The simulator's visual and contact primitives of the robot (no floor), in the MJCF's order, with the arm
    capsules whatever ``[arms] model`` says (the MJCF of arm bodies)."""
    import mujoco

    m = build_mujoco_model(robot, floor=False, arms=bool(robot.arms))
    out = []
    for i in range(m.ngeom):
        t = int(m.geom_type[i])
        if t == mujoco.mjtGeom.mjGEOM_BOX:
            kind, size = "box", tuple(float(x) for x in m.geom_size[i])
        elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
            kind, size = "capsule", (float(m.geom_size[i][0]), float(m.geom_size[i][1]))
        else:
            continue
        R = np.zeros(9)
        mujoco.mju_quat2Mat(R, m.geom_quat[i])
        body = m.body(int(m.geom_bodyid[i])).name
        out.append(Primitive(m.geom(i).name, kind, _link_of(body), size, np.array(m.geom_pos[i], float),
                             R.reshape(3, 3), tuple(float(x) for x in m.geom_rgba[i])))
    return out


def links(robot: RobotConfig) -> list[Link]:
    """The kinematic tree: base, each leg's five joints (right leg first) from the pinocchio model, then each arm's
    three joints (right arm first) from ``[arms]`` (none for a robot file without an ``[arms]`` table)."""
    from bruce.model.pin_model import build_model   # pinocchio: heavy, only when a view is built

    model = build_model(robot)
    out = [Link(BASE_LINK, None, np.zeros(3), np.eye(3), -1)]
    names = list(model.names)
    for jid in range(2, model.njoints):
        parent = model.parents[jid]
        pl = model.jointPlacements[jid]
        out.append(Link(names[jid], BASE_LINK if parent == 1 else names[parent], np.array(pl.translation),
                        np.array(pl.rotation), jid - 2))
    if robot.arms:
        joints = load_arms(robot).joints
        for k, js in enumerate(joints):
            parent = BASE_LINK if js.index == 0 else joints[k - 1].name
            out.append(Link(js.name, parent, np.asarray(js.p_parent, float), np.asarray(js.R_parent, float),
                            N_LEG + k))
    return out


def rot_z(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class RobotPoser:
    """World poses of the links and primitives from the base pose, the 10 leg DH angles and the 6 arm angles (pure,
    no I/O). ``q_arms=None``: the arms at the configured held posture ``arms.hold``."""

    def __init__(self, robot: RobotConfig):
        self.links = links(robot)
        self.primitives = primitives(robot)
        self.hold = np.asarray(load_arms(robot).hold, float) if robot.arms else np.zeros(0)
        self.arm_links = [ln for ln in self.links if ln.q_index >= N_LEG]

    def angles(self, q: np.ndarray, q_arms: np.ndarray | None = None) -> np.ndarray:
        """The joint vector of :class:`Link` ``q_index``: ``q`` (10 leg DH angles [rad]) then ``q_arms`` (6 [rad], the
        ``arms`` segment's order; None or not finite: ``arms.hold``)."""
        arms = self.hold if q_arms is None else np.asarray(q_arms, float)
        if arms.shape != self.hold.shape or not np.all(np.isfinite(arms)):
            arms = self.hold
        return np.concatenate([np.asarray(q, float)[:N_LEG], arms])

    def link_poses(self, p_wb: np.ndarray, R_wb: np.ndarray, q: np.ndarray,
                   q_arms: np.ndarray | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``{link: (p_wl, R_wl)}`` in world; ``q``: 10 DH angles [rad], right leg first; ``q_arms``: see
        :meth:`angles`."""
        qq = self.angles(q, q_arms)
        poses: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for ln in self.links:
            if ln.parent is None:
                poses[ln.name] = (np.asarray(p_wb, float), np.asarray(R_wb, float))
                continue
            p_par, R_par = poses[ln.parent]
            poses[ln.name] = (p_par + R_par @ ln.p, R_par @ ln.R @ rot_z(float(qq[ln.q_index])))
        return poses

    def local_transforms(self, q: np.ndarray,
                         q_arms: np.ndarray | None = None) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """``{link: (p, R)}`` of each non-base link in its parent link (joint placement, then joint rotation)."""
        qq = self.angles(q, q_arms)
        return {ln.name: (ln.p, ln.R @ rot_z(float(qq[ln.q_index]))) for ln in self.links if ln.parent is not None}


def quat_wxyz(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) of a rotation matrix (Shepperd's method)."""
    R = np.asarray(R, float)
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * np.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s]
    else:
        s = 2.0 * np.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    return q / np.linalg.norm(q)


def support_polygon(p_w_foot: np.ndarray, contact: np.ndarray, half_width: float) -> np.ndarray:
    """Convex hull (counter-clockwise, (n, 2) xy [m], world) of the contact capsules in contact.

    ``p_w_foot``: (2, 4, 3) foot points [leg r, l][toe, heel, mid, ankle]; ``contact``: (4,) toe_r, heel_r, toe_l,
    heel_l; ``half_width``: half the capsules' lateral length (each contact is a segment across the foot)."""
    pts = []
    for leg in range(2):
        toe, heel = p_w_foot[leg, 0, :2], p_w_foot[leg, 1, :2]
        d = toe - heel
        n = np.linalg.norm(d)
        lat = np.array([-d[1], d[0]]) / n if n > 1e-9 else np.array([0.0, 1.0])
        for k, c in enumerate((toe, heel)):
            if contact[2 * leg + k]:
                pts += [c + half_width * lat, c - half_width * lat]
    if not pts:
        return np.zeros((0, 2))
    return _hull(np.array(pts))


def _hull(P: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain: convex hull of points (n, 2), counter-clockwise, no repeated end point."""
    P = np.unique(np.round(P, 12), axis=0)
    if len(P) < 3:
        return P

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for p in P:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list = []
    for p in P[::-1]:
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])
