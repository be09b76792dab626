"""Execute an excitation plan on the simulated robot hung by the torso and record the joint data.

The MuJoCo model is generated from a :class:`RobotConfig` (the nominal one or a perturbed "true" robot from
:mod:`bruce.sysid.perturb`) with :func:`bruce.model.mjcf.build_mjcf`, without floor, and with the torso's free joint
removed: the torso is welded to the world, upright, at ``hang_height``. Joint tracking is PD plus the NOMINAL model's
inverse dynamics feed-forward (what the real robot has), clamped to ``actuators.torque_max``.

Schedule (``segment`` per recorded sample): 0 = quintic blends (stand -> excitation start, excitation -> validation
start; not used by the fit), 1 = excitation periods, 2 = held-out validation periods.

Record (``.npz``): ``t`` [s], ``q`` [rad], ``dq`` [rad/s], ``ddq_sim`` [rad/s^2] (MuJoCo's ``qacc`` of the step, for
reference; the fit differentiates ``dq`` by default), ``tau`` [N m] (applied motor torque plus the optional
measurement noise), ``tau_cmd`` (applied), ``segment``, ``perturb_seed`` (-1: nominal robot), ``true_params``
(110, the simulated robot's parameters, for error reports only), ``nominal_params`` (110), ``plan`` (TOML text),
``dt_record`` [s], ``noise_tau`` [N m], ``wrench`` (N x 6: force [N], torque [N m] of the world on the torso
at the hanging point, torso frame; a 6-axis load cell in the hanger, plus optional noise) and ``wrench_true``. Joint order: the package's (right leg hip yaw .. ankle, then left).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bruce.config import RobotConfig, require_keys
from bruce.model.mjcf import TIMESTEP, build_mjcf
from bruce.model.structure import all_joints
from bruce.sysid.excitation import FourierTrajectory
from bruce.sysid.params import robot_params
from bruce.sysid.regressor import FixedBaseRegressor


@dataclass(frozen=True)
class RunSettings:
    """``[run]`` of ``config/sysid.toml``."""

    kp: np.ndarray                 # N m/rad (5)
    kd: np.ndarray                 # N m s/rad (5)
    ramp_s: float
    record_decimation: int
    excitation_periods: int
    validation_periods: int
    hang_height: float             # m

    KEYS = ("kp", "kd", "ramp_s", "record_decimation", "excitation_periods", "validation_periods", "hang_height")

    @classmethod
    def from_dict(cls, d: dict) -> "RunSettings":
        """Every key of the table required (:func:`bruce.config.require_keys`)."""
        d = require_keys(d, cls.KEYS, "sysid.toml [run]")
        return cls(np.asarray(d["kp"], float), np.asarray(d["kd"], float), float(d["ramp_s"]),
                   int(d["record_decimation"]), int(d["excitation_periods"]), int(d["validation_periods"]),
                   float(d["hang_height"]))


def _set_joint_attrs(xml: str, names: list[str], joints: dict[str, np.ndarray]) -> str:
    """Set ``armature`` and add ``damping`` / ``frictionloss`` on the named hinge joints of generated MJCF."""
    import re

    for i, n in enumerate(names):
        pat = re.compile(rf'(<joint name="{re.escape(n)}" [^>]*?)armature="[^"]*"/>')
        if not pat.search(xml):
            raise RuntimeError(f"unexpected MJCF layout: joint {n!r} not found")
        xml = pat.sub(lambda m: f'{m.group(1)}armature="{joints["armature"][i]:.17g}" '
                      f'damping="{joints["damping"][i]:.17g}" frictionloss="{joints["frictionloss"][i]:.17g}"/>',
                      xml, count=1)
    return xml


def hung_mjcf(robot: RobotConfig, height: float, timestep: float | None = None,
              joints: dict[str, np.ndarray] | None = None) -> str:
    """MJCF of ``robot`` with the torso welded to the world (no free joint, no floor) at ``height`` [m], and a
    6-axis force/torque sensor at the hanging point (torso frame origin): sensors ``hang_force``, ``hang_torque``
    give the wrench the world exerts on the torso in the torso frame (= pinocchio's free-flyer rows of rnea)."""
    xml = build_mjcf(robot, timestep=TIMESTEP if timestep is None else timestep, floor=False)
    for old, new in (('<freejoint name="root"/>', '<site name="hang" pos="0 0 0" size="0.005"/>'),
                     ('<body name="base" pos="0 0 0.5">', f'<body name="base" pos="0 0 {height:.17g}">'),
                     ("<sensor>", '<sensor>\n    <force name="hang_force" site="hang"/>\n'
                                  '    <torque name="hang_torque" site="hang"/>')):
        if old not in xml:
            raise RuntimeError(f"unexpected MJCF layout: {old!r} not found")
        xml = xml.replace(old, new, 1)
    if joints is not None:
        from bruce.model.structure import all_joints

        xml = _set_joint_attrs(xml, [j.name for j in all_joints(robot)], joints)
    return xml


def quintic_blend(q0, v0, a0, q1, v1, a1, T: float, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Quintic per joint from state 0 to state 1 over ``T`` [s] (positions, rates, accelerations matched), at ``t``."""
    M = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
                  [1, T, T ** 2, T ** 3, T ** 4, T ** 5], [0, 1, 2 * T, 3 * T ** 2, 4 * T ** 3, 5 * T ** 4],
                  [0, 0, 2, 6 * T, 12 * T ** 2, 20 * T ** 3]], float)
    C = np.linalg.solve(M, np.vstack([q0, v0, a0, q1, v1, a1]))  # 6 x n
    P = np.vander(t, 6, increasing=True)
    dP = np.column_stack([np.zeros_like(t), np.ones_like(t), 2 * t, 3 * t ** 2, 4 * t ** 3, 5 * t ** 4])
    ddP = np.column_stack([np.zeros_like(t), np.zeros_like(t), 2 * np.ones_like(t), 6 * t, 12 * t ** 2, 20 * t ** 3])
    return P @ C, dP @ C, ddP @ C


def schedule(robot: RobotConfig, excitation: FourierTrajectory, validation: FourierTrajectory | None,
             s: RunSettings, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Desired ``q, dq, ddq`` (n x 10) and ``segment`` (n) at every physics step of ``dt`` [s]."""
    stand = np.tile(robot.joints.stand, 2)
    z = np.zeros(10)
    parts = []

    def blend(state0, traj: FourierTrajectory):
        n = int(round(s.ramp_s / dt))
        t = np.arange(n) * dt
        q1, v1, a1 = (x[0] for x in traj.evaluate(0.0))
        q, v, a = quintic_blend(*state0, q1, v1, a1, s.ramp_s, t)
        parts.append((q, v, a, np.zeros(n, int)))

    def periods(traj: FourierTrajectory, count: int, seg: int):
        n = int(round(count * traj.period / dt))
        q, v, a = traj.evaluate(np.arange(n) * dt)
        parts.append((q, v, a, np.full(n, seg)))
        return tuple(x[0] for x in traj.evaluate(n * dt))

    blend((stand, z, z), excitation)
    end = periods(excitation, s.excitation_periods, 1)
    if validation is not None:
        blend(end, validation)
        periods(validation, s.validation_periods, 2)
    return tuple(np.concatenate([p[i] for p in parts]) for i in range(4))  # type: ignore[return-value]


def simulate(true_robot: RobotConfig, nominal: RobotConfig, excitation: FourierTrajectory,
             validation: FourierTrajectory | None, s: RunSettings, noise_tau: float = 0.0, noise_seed: int = 0,
             timestep: float | None = None, noise_wrench: float = 0.0,
             true_joints: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Run the schedule on ``true_robot`` hung by the torso with PD + ``nominal`` feed-forward; the record dict
    (see the module docstring, without the metadata keys). ``true_joints`` (:func:`bruce.sysid.perturb.perturb_joints`)
    gives the simulated joints armature, viscous damping and dry friction (recorded as ``true_joint``, 30)."""
    import mujoco


    m = mujoco.MjModel.from_xml_string(hung_mjcf(true_robot, s.hang_height, timestep, true_joints))
    d = mujoco.MjData(m)
    dt = float(m.opt.timestep)
    names = [j.name for j in all_joints(true_robot)]
    qadr = np.array([m.joint(n).qposadr[0] for n in names])
    vadr = np.array([m.joint(n).dofadr[0] for n in names])
    aadr = np.array([m.actuator(n).id for n in names])
    qd, dqd, ddqd, seg = schedule(nominal, excitation, validation, s, dt)
    ff = FixedBaseRegressor.from_robot(nominal).torques(robot_params(nominal), qd, dqd, ddqd)
    kp, kd = np.tile(s.kp, 2), np.tile(s.kd, 2)
    tmax = true_robot.actuators.torque_max
    d.qpos[qadr] = qd[0]
    d.qvel[vadr] = dqd[0]
    mujoco.mj_forward(m, d)
    dec = max(1, s.record_decimation)
    n = len(seg)
    idx = np.arange(0, n, dec)
    rec = {k: np.empty((len(idx), 10)) for k in ("q", "dq", "ddq_sim", "tau_cmd")}
    rec["wrench_true"] = np.empty((len(idx), 6))
    wadr = np.r_[m.sensor("hang_force").adr[0] + np.arange(3), m.sensor("hang_torque").adr[0] + np.arange(3)]
    r = 0
    for k in range(n):
        q = d.qpos[qadr]
        dq = d.qvel[vadr]
        u = np.clip(ff[k] + kp * (qd[k] - q) + kd * (dqd[k] - dq), -tmax, tmax)
        d.ctrl[aadr] = u
        take = k % dec == 0
        if take:
            rec["q"][r] = q
            rec["dq"][r] = dq
            rec["tau_cmd"][r] = u
        mujoco.mj_step(m, d)
        if take:
            rec["ddq_sim"][r] = d.qacc[vadr]
            rec["wrench_true"][r] = d.sensordata[wadr]
            r += 1
    rng = np.random.default_rng(noise_seed)
    rec["tau"] = rec["tau_cmd"] + (rng.normal(scale=noise_tau, size=rec["tau_cmd"].shape) if noise_tau > 0 else 0)
    rec["wrench"] = rec["wrench_true"] + (rng.normal(scale=noise_wrench, size=rec["wrench_true"].shape)
                                          if noise_wrench > 0 else 0)
    rec["t"] = idx * dt
    rec["segment"] = seg[idx]
    rec["q_des"] = qd[idx]
    rec["dt_record"] = np.array(dt * dec)
    rec["noise_tau"] = np.array(noise_tau)
    rec["true_params"] = robot_params(true_robot)
    rec["nominal_params"] = robot_params(nominal)
    if true_joints is not None:
        rec["true_joint"] = np.concatenate([true_joints[k] for k in ("armature", "damping", "frictionloss")])
    return rec
