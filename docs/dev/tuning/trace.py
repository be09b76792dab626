"""Trace one push run: python trace.py SHIFT [VX] OUT.npz  (per tick: true CoM/DCM, est, plan, contacts)."""
import sys
import numpy as np
from bruce.config import load_robot
from bruce.sim.settings import load_sim_settings
from bruce.sim.scenario import scenario, with_overrides, parse_push
from bruce.threads.inline import run_inline
from bruce.threads.sim_driver import SimDriverComponent
from bruce.threads.stack import PIPELINE, make_component
r = load_robot(); s = load_sim_settings()
sh = float(sys.argv[1]); vx = float(sys.argv[2]); out = sys.argv[3]
sc = with_overrides(scenario("push"), vx=vx if vx != 0.3 else None,
                    pushes=[parse_push(f"{2+sh+2*i}:12:{a}") for i, a in enumerate([90, -90, 0, 180])])
drv = SimDriverComponent(r, s, sc); comps = [make_component(n, r) for n in PIPELINE]
rows = []
def on_tick(k, bb):
    st, pl = bb["state"], bb["plan"]
    d = drv.drv.data
    R = st["R_wb"]
    rows.append(np.concatenate([[k * s.control_dt], st["p_wcom"], st["v_wcom"], st["dcm"], st["p_w_foot"].ravel(),
                                st["contact"].astype(float).ravel(), [st["phase"], pl["phase"], pl["stance_leg"],
                                pl["t_in_step"], pl["T_step"]], pl["p_w_stance"], pl["p_w_target"], pl["dcm_ref"],
                                [np.degrees(np.arccos(np.clip(R[2, 2], -1, 1)))], d.qpos[:3], d.qvel[:3],
                                bb["command_joints"]["tau_ff"], d.qpos[3:7], [np.arctan2(R[1, 0], R[0, 0]), pl["yaw_ref"]],
                                comps[2].wbc.cmd.forces.ravel(), pl["v_wcom_ref"], pl["p_wcom_ref"]]))
    return False
run_inline(drv, comps, int(sc.duration / s.control_dt), on_tick)
m = drv.metrics.summary()
print(m["fell"], m["t_fell"], [p["survived"] for p in m["pushes"]])
np.save(out, np.array(rows))
