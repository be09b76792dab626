# Issue 22: where the footstep planner's qp_n3 p99 comes from. Replays the calls of `bruce bench plan` (its
# recorded reduced-order walk), times each FootstepPlanner.update (start_step included at a step switch), splits
# the step-switch calls from the re-plans and counts their OSQP iterations. Run: python docs/dev/issue-22-qp-tail.py
import gc, time, numpy as np
from bruce.bench.plan import _record
from bruce.control.dcm.params import load_gait
from bruce.control.dcm.footstep_qp import FootstepPlanner
params = load_gait("bruce.walk")
calls = _record(params, 3, False)
print("calls", len(calls))
legs = [c[1] for c in calls]
switch = [i == 0 or legs[i] != legs[i-1] for i in range(len(calls))]
print("switch fraction", np.mean(switch))
ts = []
for rep in range(4):
    pl = FootstepPlanner(params, preview=3, fixed_timing=False)
    gc.disable()
    tt = []
    prev = None
    for c in calls:
        t0 = time.perf_counter_ns()
        if c[1] != prev:
            pl.start_step(c[1], c[2]); prev = c[1]
        pl.update(*c)
        tt.append(time.perf_counter_ns() - t0)
    gc.enable()
    ts.append(tt)
t = np.min(np.array(ts), axis=0) / 1e3
sw = np.array(switch)
print("p50 %.1f p99 %.1f" % (np.percentile(t, 50), np.percentile(t, 99)))
print("non-switch p99 %.1f max %.1f; switch p50 %.1f min %.1f" % (np.percentile(t[~sw], 99), t[~sw].max(), np.percentile(t[sw], 50), t[sw].min()))
order = np.argsort(t)[::-1][: int(0.02 * len(t))]
print("top 2%:", sum(sw[order]), "of", len(order), "are switches")
import cProfile, pstats
pl = FootstepPlanner(params, preview=3, fixed_timing=False)
prev = None
its_sw, its = [], []
pr = cProfile.Profile()
for c in calls:
    s = c[1] != prev
    if s:
        pl.start_step(c[1], c[2]); prev = c[1]
        pr.enable()
    plan = pl.update(*c)
    if s:
        pr.disable()
    it = getattr(plan, "iterations", None)
    (its_sw if s else its).append(it)
print("iterations switch", its_sw[:10], "normal mean", np.mean([i for i in its if i is not None]) if its and its[0] is not None else None)
pstats.Stats(pr).sort_stats("tottime").print_stats(12)
