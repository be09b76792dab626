"""Issue 23: the complementary filter and the Kalman filter against MuJoCo truth on the same runs.

Each run is one closed-loop inline run (``bruce.threads.inline.run_inline``) of the stack with the estimator that
``--control`` selects. Two shadow estimators (complementary, kalman) read the same ``sense``/``joints``/``plan``
records the stack's estimation reads (after each driver step, before the next tick) and are compared with the
MuJoCo state at that instant: base velocity (world), orientation (full angle and tilt), and base position drift per
flight phase (the change of the position error from the last tick with a foot on the ground to the first one with a
foot on the ground again, true contacts; ``drift_landed``: to 0.1 s after that touchdown, the landing transient
included). Flight phases shorter than 2 ticks are ignored. The first second (standing up) is left out.

    python docs/dev/issue-23-estimation-compare.py [--duration 10] [--realism] [--control complementary|kalman]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from bruce.config import load_robot
from bruce.control.estimator import Estimator, load_estimator_params
from bruce.control.kalman import KalmanEstimator, load_kalman_params
from bruce.sim.realism import Realism, load_realism
from bruce.sim.scenario import scenario, with_overrides
from bruce.sim.settings import load_sim_settings
from bruce.threads.inline import run_inline
from bruce.threads.loop import Gate, fall_rule, fell_fault
from bruce.threads.sim_driver import SimDriverComponent
from bruce.threads.stack import PIPELINE, make_component

RUNS = {"walk": ("walk", "walk", None), "run": ("march", "run", 0.3), "hop1": ("march", "hop1", None)}


class Shadow:
    def __init__(self, est):
        self.est = est
        self.v, self.R, self.p = [], [], []

    def step(self, t, bb):
        s, j, p = bb["sense"], bb["joints"], bb["plan"]
        gyro = s["gyro"] if s["imu_fresh"] else np.zeros(3)
        o = self.est.step(t, s["accel"], gyro, j["q"], j["dq"], s["contacts"].astype(bool),
                          phase_hint=int(p["phase"]))
        self.v.append(o.v_wb.copy())
        self.R.append(o.R_wb.copy())
        self.p.append(o.p_wb.copy())


def _angle(R):
    return np.arccos(np.clip((np.trace(R, axis1=1, axis2=2) - 1) / 2, -1, 1))


def metrics(sh: Shadow, T: dict, skip: int) -> dict:
    v, R, p = np.array(sh.v)[skip:], np.array(sh.R)[skip:], np.array(sh.p)[skip:]
    vt, Rt, pt, air = T["v"][skip:], T["R"][skip:], T["p"][skip:], T["air"][skip:]
    ev = v - vt
    Rerr = np.einsum("nji,njk->nik", Rt, R)
    zt = Rt[:, :, 2]                                   # body z in world: tilt error = angle between the two
    tilt = np.arccos(np.clip(np.einsum("ni,ni->n", zt, R[:, :, 2]), -1, 1))
    ep = p - pt
    drifts, dz, landed = [], [], []
    land = 50                                          # ticks (0.1 s) after touchdown: the landing transient
    k = 0
    n = len(air)
    while k < n:
        if air[k]:
            a = k
            while k < n and air[k]:
                k += 1
            if k - a >= 2 and a > 0 and k < n:
                d = ep[k] - ep[a - 1]
                drifts.append(float(np.linalg.norm(d)))
                dz.append(float(abs(d[2])))
                landed.append(float(np.linalg.norm(ep[min(k + land, n - 1)] - ep[a - 1])))
        else:
            k += 1
    return {"rms_v": float(np.sqrt(np.mean(np.sum(ev ** 2, 1)))),
            "rms_vxy": float(np.sqrt(np.mean(np.sum(ev[:, :2] ** 2, 1)))),
            "rms_vz": float(np.sqrt(np.mean(ev[:, 2] ** 2))),
            "rms_angle_deg": float(np.degrees(np.sqrt(np.mean(_angle(Rerr) ** 2)))),
            "rms_tilt_deg": float(np.degrees(np.sqrt(np.mean(tilt ** 2)))),
            "flights": len(drifts),
            "drift_mean_cm": 100 * float(np.mean(drifts)) if drifts else None,
            "drift_max_cm": 100 * float(np.max(drifts)) if drifts else None,
            "drift_z_mean_cm": 100 * float(np.mean(dz)) if dz else None,
            "drift_landed_mean_cm": 100 * float(np.mean(landed)) if landed else None}


def run(name: str, duration: float, realism: bool, control: str) -> dict:
    robot = load_robot()
    scen, gait, vx = RUNS[name]
    sc = with_overrides(scenario(scen), duration=duration, vx=vx, gait=gait)
    settings = load_sim_settings()
    drv = SimDriverComponent(robot, settings, sc)
    if realism:           # config/sim.toml [realism] with enabled = true (whatever its default)
        drv.drv.realism = Realism(load_realism(enabled=True))
    comps = [make_component(n, robot, gait) for n in PIPELINE]
    if control == "kalman":
        comps[PIPELINE.index("estimation")].est = KalmanEstimator(robot, *load_kalman_params())
    shadows = {"complementary": Shadow(Estimator(robot, load_estimator_params())),
               "kalman": Shadow(KalmanEstimator(robot, *load_kalman_params()))}
    T = {"v": [], "R": [], "p": [], "air": []}
    md = drv.drv

    def on_tick(k, bb):
        t = int(round(drv.t * 1e9)) * 1e-9
        for sh in shadows.values():
            sh.step(t, bb)
        pw, Rw = md.base_pose()
        vw, _ = md.base_twist()
        T["p"].append(pw)
        T["R"].append(Rw)
        T["v"].append(vw)
        T["air"].append(not (md.contact_forces() > 0.0).any())
        return False

    n = int(round(sc.duration / settings.control_dt))
    gate = Gate(None, fall_rule())
    run_inline(drv, comps, n, on_tick=on_tick, gate=gate)
    T = {k: np.asarray(v) for k, v in T.items()}
    fell = fell_fault(gate)
    skip = int(round(1.0 / settings.control_dt))     # the first second: standing up / settling
    return {"run": name, "gait": gait, "control": control, "realism": realism, "fell": fell is not None,
            "flight_fraction": float(T["air"][skip:].mean()),
            **{k: metrics(sh, T, skip) for k, sh in shadows.items()}}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--realism", action="store_true", help="the realistic sim (IMU noise/bias, encoders, latency)")
    ap.add_argument("--control", choices=("complementary", "kalman"), default="complementary")
    ap.add_argument("--runs", default="walk,run,hop1")
    a = ap.parse_args()
    for name in a.runs.split(","):
        print(json.dumps(run(name, a.duration, a.realism, a.control)), flush=True)


if __name__ == "__main__":
    main()
