"""Inline closed loop for tests: MuJoCo driver (bruce.sim.driver) + Estimator + WholeBodyController, stepped in
order in one process (no shared memory), with MuJoCo ground truth recorded per control tick.

Not a pytest module (no ``test_`` prefix); imported by tests/test_wbc*.py and tests/test_estimator*.py.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import mujoco
import numpy as np

from bruce.control.estimator import Estimator, EstimatorOutput, load_estimator_params
from bruce.control.wbc import JointCommand, WbcReferences, WholeBodyController, load_wbc_params
from bruce.sim.driver import MujocoDriver, Push
from bruce.sim.settings import load_sim_settings

RefFn = Callable[[float, EstimatorOutput, WbcReferences], None]
"""Updates the references in place at time t from the estimate (and the initial hold references)."""


@dataclass
class Log:
    """Per control tick: time, truth and estimate, commands, contact forces (MuJoCo, world, per contact geom)."""

    t: list = field(default_factory=list)
    p_true: list = field(default_factory=list)
    R_true: list = field(default_factory=list)
    v_true: list = field(default_factory=list)
    w_true: list = field(default_factory=list)
    com_true: list = field(default_factory=list)
    p_est: list = field(default_factory=list)
    R_est: list = field(default_factory=list)
    v_est: list = field(default_factory=list)
    com_est: list = field(default_factory=list)
    feet_true: list = field(default_factory=list)  # (4, 3) toe/heel sites in world
    f_mj: list = field(default_factory=list)      # (4, 3) world contact forces on the toe/heel capsules
    f_qp: list = field(default_factory=list)      # (4, 3) QP forces
    tau: list = field(default_factory=list)
    ok: list = field(default_factory=list)
    fallback: list = field(default_factory=list)
    mode: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


FOOT_GEOMS = ("toe_r", "heel_r", "toe_l", "heel_l")


def contact_forces_world(drv: MujocoDriver) -> np.ndarray:
    """World-frame force (4, 3) the ground applies to each foot contact capsule (toe_r, heel_r, toe_l, heel_l)."""
    m, d = drv.model, drv.data
    geoms = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in FOOT_GEOMS]
    out = np.zeros((4, 3))
    f6 = np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        for k, g in enumerate(geoms):
            if c.geom1 == g or c.geom2 == g:
                mujoco.mj_contactForce(m, d, i, f6)
                frame = c.frame.reshape(3, 3)          # rows: contact normal, tangents (world)
                f = frame.T @ f6[:3]                   # force on geom2 from geom1, world
                out[k] += f if c.geom2 == g else -f
    return out


class Loop:
    """Driver + estimator + controller; ``run(T)`` steps the closed loop for ``T`` seconds of simulated time."""

    def __init__(self, robot, pushes: tuple[Push, ...] = (), ref_fn: RefFn | None = None,
                 estimator: Estimator | None = None, controller: WholeBodyController | None = None,
                 use_truth: bool = False, **sim_overrides):
        self.robot = robot
        self.drv = MujocoDriver(robot, load_sim_settings(**sim_overrides), pushes=pushes)
        self.est = estimator or Estimator(robot, load_estimator_params())
        self.wbc = controller or WholeBodyController(robot, load_wbc_params())
        self.ref_fn = ref_fn
        self.ref: WbcReferences | None = None
        self.ref0: WbcReferences | None = None
        self.log = Log()
        self.use_truth = use_truth
        self.cmd: JointCommand | None = None
        self._site_ids = [mujoco.mj_name2id(self.drv.model, mujoco.mjtObj.mjOBJ_SITE, n)
                          for n in FOOT_GEOMS]

    def tick(self) -> None:
        drv = self.drv
        q, dq, _ = drv.read_joints()
        acc, gyr, con = drv.read_sense()
        o = self.est.step(drv.t, acc, gyr, q, dq, con, phase_hint=None if self.ref is None else self.ref.phase)
        if self.ref is None:
            self.ref = WbcReferences.hold(o)
            self.ref0 = WbcReferences.hold(o)
        if self.ref_fn is not None:
            self.ref_fn(drv.t, o, self.ref)
        c = self.wbc.step(drv.t, o, self.ref)
        self.cmd = c
        t_ns = int(round(drv.t * 1e9))
        drv.command(c, written_ns=t_ns, now_ns=t_ns)  # written and applied at the same simulated instant
        L = self.log
        p, R = drv.base_pose()
        v, w = drv.base_twist()
        L.t.append(drv.t)
        L.p_true.append(p)
        L.R_true.append(R)
        L.v_true.append(v)
        L.w_true.append(w)
        L.com_true.append(drv.com())
        L.p_est.append(o.p_wb.copy())
        L.R_est.append(o.R_wb.copy())
        L.v_est.append(o.v_wb.copy())
        L.com_est.append(o.p_com.copy())
        L.feet_true.append(np.array([drv.data.site_xpos[i] for i in self._site_ids]))
        L.f_mj.append(contact_forces_world(drv))
        L.f_qp.append(c.forces.copy())
        L.tau.append(c.tau_ff.copy())
        L.ok.append(c.status.solver_ok)
        L.fallback.append(c.status.fallback)
        L.mode.append(c.mode)
        drv.step()

    def run(self, T: float) -> dict[str, np.ndarray]:
        n = int(round(T / self.drv.settings.control_dt))
        for _ in range(n):
            self.tick()
        return self.log.arrays()
