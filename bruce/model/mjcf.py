"""The MuJoCo model of BRUCE (MJCF XML), generated from :mod:`bruce.model.structure`.

Only primitive geoms: a torso box, thigh and shank capsules (visual, no collision) and, on each foot, a toe and a heel
contact capsule lying along the foot's lateral axis whose lowest line is at the sole (``a5`` below the ankle axis), at
the toe/heel offsets. Bodies carry explicit ``<inertial>`` elements copied from the config, so MuJoCo's dynamics equal
pinocchio's (``tests/test_model_consistency.py``). Joint angles are DH angles, as everywhere in the package.

Arms (issue 25): with ``[arms] model = "bodies"`` the base carries the torso of :func:`bruce.model.arms.torso_inertia`
and the six arm joints follow the legs (``qpos[17:23]``, ``qvel[16:22]``, right arm first), with visual capsules,
the servo's back-EMF as joint damping (``stall_torque / no_load_speed``, integrated implicitly) and one motor each,
after every other actuator (found by name: :mod:`bruce.sim.arm_servos`). ``arms=True``/``False`` overrides the
config (``bruce model check`` builds both).

MuJoCo conventions (differ from pinocchio): free-joint ``qpos = [p_wb, quat_wb (w, x, y, z), theta]``,
``qvel = [v_wb (world), w_bb (base), thetadot]``.
"""

from __future__ import annotations

import numpy as np

from bruce import GRAVITY
from bruce.config import RobotConfig
from bruce.enums import LEGS
from bruce.model.arms import ArmsConfig, load_arms, torso_inertia
from bruce.model.structure import foot_points, leg_joints

TIMESTEP = 0.0005
"""Default physics step [s] (2 kHz)."""


def _f(v) -> str:
    return " ".join(f"{float(x):.17g}" for x in np.ravel(v))


def _quat_wxyz(R: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R, dtype=float).ravel())
    return q


def _inertial(li) -> str:
    if li.mass <= 0:
        return ""
    I = li.inertia
    full = [I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]
    return f'<inertial pos="{_f(li.com)}" mass="{li.mass:.17g}" fullinertia="{_f(full)}"/>'


def build_mjcf(robot: RobotConfig, timestep: float = TIMESTEP, floor: bool = True, extra_world: str = "",
               contact_solref: str = "0.005 1", extra_actuator: str = "", extra_asset: str = "",
               extra_world_end: str = "", arms: bool | None = None) -> str:
    """MJCF XML text of BRUCE standing on a floor (when ``floor``), with ``extra_world`` inserted in the worldbody
    (terrain), ``extra_actuator`` appended after the ten leg motors (so ``ctrl[:10]`` are always the legs, in the
    package's joint order) and foot contact parameters ``contact_solref``. Terrain with more parts: ``extra_asset``
    (an ``<asset>`` section, e.g. a height field) and ``extra_world_end`` (world bodies after the robot: free bodies
    there keep the robot's free joint first in ``qpos``). Both empty: the text is what it was without them."""
    arm_cfg = load_arms(robot) if robot.arms else None
    if arms is None:
        arms = arm_cfg is not None and arm_cfg.bodies
    arms_xml, arm_motors = _arms_xml(robot, arm_cfg) if arms and arm_cfg is not None else ("", "")
    torso = torso_inertia(robot, arm_cfg) if arms and arm_cfg is not None else robot.body
    g = robot.geometry
    box_half = g.get("torso_box_half", [0.05, 0.07, 0.09])
    box_c = g.get("torso_box_center", [0.02, 0.0, 0.08])
    limb_r = float(g.get("limb_radius", 0.015))
    fr = robot.foot.contact_radius
    fw = robot.foot.width / 2
    k = robot.kin

    legs_xml = []
    for leg in LEGS:
        joints = leg_joints(robot, leg)
        open_tags = []
        pending: list = []   # massless links merged into the next body (MuJoCo needs mass on moving bodies)
        for js in joints:
            if js.inertia.mass <= 0 and js.index < 4:
                pending.append(js)
                continue
            # Compose the placements of merged massless links with this one: R_body = R_a R_b ..., and express
            # each merged joint's axis and anchor in this body's frame (rotations applied in order by MuJoCo).
            R_body, p_body = np.eye(3), np.zeros(3)
            chain = pending + [js]
            for c in chain:
                p_body = p_body + R_body @ c.p_parent
                R_body = R_body @ c.R_parent
            joint_tags = []
            R_acc, p_acc = np.eye(3), np.zeros(3)   # frame of joint c in the parent-of-chain frame
            for c in chain:
                p_acc = p_acc + R_acc @ c.p_parent
                R_acc = R_acc @ c.R_parent
                axis = R_body.T @ R_acc[:, 2]
                anchor = R_body.T @ (p_acc - p_body)
                axis = np.where(np.abs(axis) < 1e-15, 0.0, axis)
                anchor = np.where(np.abs(anchor) < 1e-15, 0.0, anchor)
                joint_tags.append(f'<joint name="{c.name}" type="hinge" pos="{_f(anchor)}" axis="{_f(axis)}" '
                                  f'range="{c.lower:.17g} {c.upper:.17g}" limited="false" '
                                  f'armature="{robot.actuators.joint_armature[c.index]:.17g}"/>')
            pending = []
            body = [f'<body name="{js.name}" pos="{_f(p_body)}" quat="{_f(_quat_wxyz(R_body))}">',
                    *joint_tags, _inertial(js.inertia)]
            # visual limb along +x of the link frame to the next joint (thigh a3, shank a4)
            length = {"hip_pitch": k.a3, "knee": k.a4}.get(js.name[:-2])
            if length:
                body.append(f'<geom name="{js.name}_limb" type="capsule" size="{limb_r}" '
                            f'fromto="0 0 0 {length:.17g} 0 0" contype="0" conaffinity="0" mass="0" group="1" '
                            f'rgba="0.6 0.6 0.65 1"/>')
            open_tags.append("\n".join(b for b in body if b))
        feet = []
        for fp in foot_points(robot, leg):
            feet.append(f'<site name="{fp.name}" pos="{_f(fp.p_5)}" size="0.004" group="3"/>')
            if fp.point in ("toe", "heel"):
                # capsule axis along the ankle pitch axis (frame-5 z = lateral); centre raised by its radius so its
                # lowest line is at the sole point
                c = fp.p_5 - np.array([fr, 0.0, 0.0])
                feet.append(f'<geom name="{fp.name}" type="capsule" size="{fr:.17g}" '
                            f'fromto="{_f(c + [0, 0, -fw])} {_f(c + [0, 0, fw])}" mass="0" '
                            f'condim="3" friction="1.0 0.02 0.001" solref="{contact_solref}" rgba="0.2 0.2 0.2 1"/>')
        feet.append(f'<geom name="sole_{leg}" type="box" size="0.002 {(k.a_toe + k.a_heel) / 2:.17g} 0.01" '
                    f'pos="{k.a5 - fr:.17g} {(k.a_toe - k.a_heel) / 2:.17g} 0" contype="0" conaffinity="0" '
                    f'mass="0" group="1" rgba="0.3 0.3 0.3 1"/>')
        xml = "".join(t + "\n" for t in open_tags) + "\n".join(feet) + "\n" + "</body>\n" * len(open_tags)
        legs_xml.append(xml)

    floor_xml = ('<geom name="floor" type="plane" size="5 5 0.1" rgba="0.8 0.85 0.9 1" condim="3" '
                 'contype="0" conaffinity="1" friction="1.0 0.02 0.001"/>') if floor else ""
    return f"""<mujoco model="{robot.name}">
  <compiler angle="radian" autolimits="true" inertiafromgeom="false"/>
  <option timestep="{timestep:.17g}" gravity="0 0 -{GRAVITY!r}" integrator="implicitfast">
    <flag contact="enable"/>
  </option>
  <default>
    <!-- robot geoms collide with the world (conaffinity 1) but never with each other (conaffinity 0) -->
    <geom contype="1" conaffinity="0"/>
    <motor ctrllimited="false"/>
  </default>
  <visual><global offwidth="640" offheight="480"/></visual>{f"<asset>{extra_asset}</asset>" if extra_asset else ""}
  <worldbody>
    <light name="sun" pos="0 0 3" dir="0 0 -1" directional="true"/>
    {floor_xml}
    {extra_world}
    <body name="base" pos="0 0 0.5">
      <freejoint name="root"/>
      {_inertial(torso)}
      <geom name="torso" type="box" size="{_f(box_half)}" pos="{_f(box_c)}" mass="0"
            rgba="0.85 0.5 0.2 1"/>
      <site name="imu" pos="{_f(robot.imu_position)}" size="0.005"/>
      {legs_xml[0]}
      {legs_xml[1]}{arms_xml}
    </body>{extra_world_end}
  </worldbody>
  <actuator>
    {"".join(f'<motor name="{js.name}" joint="{js.name}"/>' for leg in LEGS for js in leg_joints(robot, leg))}
    {extra_actuator}{arm_motors}
  </actuator>
  <sensor>
    <accelerometer name="imu_acc" site="imu"/>
    <gyro name="imu_gyro" site="imu"/>
  </sensor>
</mujoco>
"""


def _arms_xml(robot: RobotConfig, arms: ArmsConfig) -> tuple[str, str]:
    """The two arm chains (bodies nested in the base, after the legs) and their motors."""
    r = float(robot.geometry.get("limb_radius", 0.015)) * 0.6
    length = {"shoulder_roll": arms.joints[2].p_parent[0], "elbow": 2 * arms.joints[2].inertia.com[0]}
    xml = []
    for side in ("r", "l"):
        chain = [js for js in arms.joints if js.leg == side]
        for js in chain:
            tags = [f'<body name="{js.name}" pos="{_f(js.p_parent)}" quat="{_f(_quat_wxyz(js.R_parent))}">',
                    f'<joint name="{js.name}" type="hinge" pos="0 0 0" axis="0 0 1" '
                    f'range="{js.lower:.17g} {js.upper:.17g}" limited="false" '
                    f'damping="{arms.servo.back_emf_damping:.17g}"/>', _inertial(js.inertia)]
            seg = length.get(js.name[:-2])
            if seg:   # visual link along +x of the link frame (upper arm to the elbow; forearm to twice its COM)
                tags.append(f'<geom name="{js.name}_limb" type="capsule" size="{r:.17g}" '
                            f'fromto="0 0 0 {float(seg):.17g} 0 0" contype="0" conaffinity="0" mass="0" group="1" '
                            f'rgba="0.6 0.6 0.65 1"/>')
            xml.append("\n".join(tags))
        xml.append("</body>\n" * len(chain))
    motors = "".join(f'<motor name="{js.name}" joint="{js.name}"/>' for js in arms.joints)
    return "\n" + "\n".join(xml), motors


def build_mujoco_model(robot: RobotConfig, **kw):
    """Compile :func:`build_mjcf` into an ``mujoco.MjModel``."""
    import mujoco

    return mujoco.MjModel.from_xml_string(build_mjcf(robot, **kw))
