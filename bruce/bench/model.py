"""Robot model timings: closed-form FK + Jacobian, IK, pinocchio dynamics update (+ whole-body kinematics, actuator maps).

Cases (each called from Python with preallocated outputs, inputs varied per call outside the timed region):

- ``fk_jacobian``: :func:`bruce.model.kinematics.leg_fk_jac`, one leg: 4 foot points, ``^bR_f``, 4 linear 3x5
  Jacobians and the angular 3x5 Jacobian;
- ``fk_jacobian_dot``: the same plus their time derivatives (:func:`leg_fk_jac_dot`);
- ``ik``: :meth:`bruce.model.ik.LegIK.solve_status`, one leg, mid-foot target, with the FK verification and the
  joint-limit check (the call a control loop makes; :meth:`LegIK.solve` adds argument conversion and is ``ik_solve``);
- ``pinocchio_update``: :meth:`bruce.model.dynamics.RobotDynamics.update` as the whole-body controller runs it
  (``points="closed_form"``): H, C v + G, A_G, A_G_dot v, CoM from pinocchio (crba, nonLinearEffects,
  computeCentroidalMapTimeVariation), the 4 contact-point Jacobians with J_dot v, ankle and foot-orientation
  Jacobians from the closed-form whole-body kinematics, all copied into the object's own arrays;
- ``pinocchio_calls`` (the in-run baseline): the same terms from pinocchio's own calls alone, outputs left in
  pinocchio's data (no copies): crba, nonLinearEffects, computeCentroidalMapTimeVariation, forwardKinematics at zero
  acceleration, updateFramePlacements, and getFrameJacobian + getFrameClassicalAcceleration of the 4 contact and 2
  ankle frames, timed alternately with ``pinocchio_update`` on the same inputs
  (:func:`bruce.bench.harness.time_pair`); ``pinocchio_update_over_calls`` is their ratio (p50, p99, CPU clock);
- ``pinocchio_update_frames``: the same update with every point term from pinocchio frames (``points="pinocchio"``,
  the independent reference path of the tests);
- ``wholebody``: :meth:`bruce.model.wholebody.WholeBodyKinematics.update` (both legs, 8 points, closed form);
- ``actuator_maps``: position, velocity and torque maps joint -> actuator, both legs.
"""

from __future__ import annotations

import argparse
import os

import numpy as np

from bruce.bench.harness import time_case, time_pair
from bruce.config import load_robot


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--n", type=int, default=20000, help="timed calls per case (default 20000)")


def run(args) -> dict:
    import pinocchio as pin

    import bruce.model.warmup  # noqa: F401  (loads every kernel before timing)
    from bruce.model import actuator as act
    from bruce.model.dynamics import RobotDynamics
    from bruce.model.ik import LegIK
    from bruce.model.kinematics import kin_params, leg_fk, leg_fk_jac, leg_fk_jac_dot
    from bruce.model.limits import LegLimits
    from bruce.model.wholebody import WholeBodyKinematics

    n = max(1000, int(getattr(args, "n", 20000)))
    robot = load_robot()
    kin = kin_params(robot)
    L = LegLimits.from_robot(robot)
    rng = np.random.default_rng(0)
    m = 256
    th = rng.uniform(L.lower, L.upper, size=(m, 5))
    th[:, 3] = np.minimum(th[:, 3], 0.0)
    for i in range(m):
        lo, hi = L.ankle_range(th[i, 3])
        th[i, 4] = rng.uniform(lo, hi)
    td = rng.normal(size=(m, 5))
    p = np.zeros((4, 3))
    R = np.zeros((3, 3))
    Jv, Jw, dJv, dJw = np.zeros((4, 3, 5)), np.zeros((3, 5)), np.zeros((4, 3, 5)), np.zeros((3, 5))
    targets = np.zeros((m, 3))
    xdirs = np.zeros((m, 3))
    for i in range(m):
        leg_fk(th[i], kin, 0, p, R)
        targets[i] = p[1]
        xdirs[i] = R[:, 0]
    cur = {"i": 0}

    def setup(i: int) -> None:
        cur["i"] = i % m

    out = {}
    out["fk_jacobian"] = time_case(lambda: leg_fk_jac(th[cur["i"]], kin, 0, p, R, Jv, Jw), n, 500, setup)
    out["fk_jacobian_dot"] = time_case(
        lambda: leg_fk_jac_dot(th[cur["i"]], td[cur["i"]], kin, 0, p, R, Jv, Jw, dJv, dJw), n, 500, setup)
    solver = LegIK(robot, "r")
    out["ik"] = time_case(lambda: solver.solve_status(targets[cur["i"]], xdirs[cur["i"]], 1), n, 500, setup)
    out["ik_solve"] = time_case(lambda: solver.solve(targets[cur["i"]], xdirs[cur["i"]], "mid"), n, 500, setup)

    dyn = RobotDynamics(robot, points="closed_form")
    qs = np.zeros((m, 17))
    vs = rng.normal(size=(m, 16))
    for i in range(m):
        quat = rng.normal(size=4)
        quat /= np.linalg.norm(quat)
        qs[i, :3] = rng.normal(scale=0.1, size=3)
        qs[i, 3:7] = quat
        qs[i, 7:12] = th[i]
        qs[i, 12:17] = th[(i + 1) % m]
    pm = dyn.model
    pd = pm.createData()
    fids = [pm.getFrameId(f) for f in dyn.contact_names] + [pm.getFrameId(f"ankle_{leg}") for leg in "rl"]
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    z16 = np.zeros(16)

    def calls() -> None:
        q, v = qs[cur["i"]], vs[cur["i"]]
        pin.crba(pm, pd, q)
        pin.nonLinearEffects(pm, pd, q, v)
        pin.computeCentroidalMapTimeVariation(pm, pd, q, v)
        pin.forwardKinematics(pm, pd, q, v, z16)
        pin.updateFramePlacements(pm, pd)
        for f in fids:
            pin.getFrameJacobian(pm, pd, f, lwa)
            pin.getFrameClassicalAcceleration(pm, pd, f, lwa)

    out["pinocchio_update"], out["pinocchio_calls"], out["pinocchio_update_over_calls"] = time_pair(
        lambda: dyn.update(qs[cur["i"]], vs[cur["i"]]), calls, n, 500, setup)
    frames = RobotDynamics(robot)
    out["pinocchio_update_frames"] = time_case(lambda: frames.update(qs[cur["i"]], vs[cur["i"]]), n, 500, setup)
    wb = WholeBodyKinematics(robot)
    Rs = np.array([np.eye(3)] * m)
    out["wholebody"] = time_case(
        lambda: wb.update(Rs[cur["i"]], qs[cur["i"], :3], vs[cur["i"]], qs[cur["i"], 7:]), n, 500, setup)
    x10 = np.ascontiguousarray(qs[:, 7:])
    y10 = np.zeros(10)

    def maps() -> None:
        x = x10[cur["i"]]
        act.actuator_from_joint_pos(x, y10)
        act.actuator_from_joint_vel(x, y10)
        act.actuator_from_joint_torque(x, y10)

    out["actuator_maps"] = time_case(maps, n, 500, setup)
    out["targets_p99_us"] = {"fk_jacobian": 5.0, "ik": 5.0, "pinocchio_update": 35.0}
    out["targets_ratio"] = {"pinocchio_update_over_calls": 1.3}
    out["load_average_1min"] = os.getloadavg()[0]      # p99 on 2 shared cores depends on it: judge with it
    return out
