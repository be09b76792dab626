"""Trace one run of the 15 N push campaign tick by tick and print its step table (issue 23, issue-23-push-gap.md).

Usage: python docs/dev/issue-23-push-gap-trace.py RUN [OUT.npz]   (a row index of docs/campaigns-push15.toml)
Per step: the touchdown time and the leg that landed, the stance's actual and planned duration, the planned foothold
(mid-foot, world), where that foot really landed (MuJoCo, 20 ms later), their difference, the swing ankle's reference
minus its estimate at the touchdown, and the estimated minus the true CoM velocity; then each step's velocity
calibration (raw per-step error and the term after it).
"""
import sys
from pathlib import Path

import numpy as np

from bruce.campaign.run import build_run_scenario
from bruce.campaign.spec import load_campaign
from bruce.config import load_robot
from bruce.control import walking as W
from bruce.threads.simrun import run_inline_scenario

rows, cal = [], []
step0, cal0 = W.WalkingController.step, W.WalkingController._calibrate


def step(self, t, est, cmd):
    o = step0(self, t, est, cmd)
    pl = self.planner.plan
    sw = 1 if self._vleg == "r" else 0
    rows.append([t, int(self.mode), t - self._t_step0, np.nan if pl is None else pl.T_s, sw,
                 *(pl.p_next if pl is not None else (np.nan, np.nan)), *np.asarray(est.v_com, float)[:2],
                 *np.asarray(est.p_wa, float)[sw, :2], *np.asarray(o.refs.p_ankle, float)[sw, :2]])
    return o


def calibrate(self, t, est, vel):
    err = np.full(2, np.nan)
    if self._com_td is not None and t > self._t_td:
        v = (np.asarray(est.p_com, float)[:2] - self._com_td) / (t - self._t_td)
        c, s = np.cos(self._yaw), np.sin(self._yaw)
        err = np.array(vel[:2]) - np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])
    cal0(self, t, est, vel)
    cal.append((t, *err, *self._v_corr))


W.WalkingController.step, W.WalkingController._calibrate = step, calibrate
c = load_campaign(Path(__file__).resolve().parents[1] / "campaigns-push15.toml")
i = int(sys.argv[1])
drv, s = run_inline_scenario(load_robot(), build_run_scenario(c.fixed, c.run_inputs(i)))
print("run", i, c.run_inputs(i), "fell", s["fell"], s["t_fell"])
C, L = np.array(rows), drv.log.arrays()
if len(sys.argv) > 2:
    np.savez(sys.argv[2], ctl=C, **{f"log_{k}": v for k, v in L.items()})
lt, feet, com = L["t"], L["feet"], L["com"]
print("t_td  leg T_act T_plan | planned (x, y) | landed (x, y) | landed-planned cm | swing ref-est cm | v est-true")
for k in range(1, len(C)):
    if not (C[k, 2] < C[k - 1, 2] - 0.05 and C[k, 1] == C[k - 1, 1]):
        continue
    p = C[k - 1]
    leg = int(p[4])                                    # the swing leg of the stance that ended: 0 r, 1 l
    j = min(np.searchsorted(lt, C[k, 0] + 0.02), len(lt) - 1)
    j0 = min(max(np.searchsorted(lt, p[0]), 1), len(lt) - 2)
    v_true = (com[j0 + 1, :2] - com[j0 - 1, :2]) / (lt[j0 + 1] - lt[j0 - 1])
    e, lag = 100 * (feet[j, leg, :2] - p[5:7]), 100 * (p[11:13] - p[9:11])
    print(f"{C[k, 0]:.3f} {'rl'[leg]} {p[2]:.3f} {p[3]:.3f} | ({p[5]:.3f}, {p[6]:.3f}) | ({feet[j, leg, 0]:.3f}, "
          f"{feet[j, leg, 1]:.3f}) | ({e[0]:5.1f}, {e[1]:5.1f}) | ({lag[0]:5.1f}, {lag[1]:5.1f}) | "
          f"({p[7] - v_true[0]:5.2f}, {p[8] - v_true[1]:5.2f})")
print("calibration: t, raw error x y [m/s], term x y [m/s]")
for r in cal:
    print(" ".join(f"{x:7.3f}" for x in r))
