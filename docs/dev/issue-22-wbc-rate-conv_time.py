"""Per call, thread CPU [us] of the record conversions, today's function and the new path on the same inputs, every
tick of an inline walk (alternating which runs first). Prints p50/p99 of each."""
import sys, time
import numpy as np
from bruce.config import load_robot
from bruce.sim.scenario import scenario, with_overrides
from bruce.control.wbc import WbcReferences
from bruce.threads import records
from bruce.threads.simrun import run_inline_scenario

T = {"walking_to_plan": [], "PlanWriter": [], "plan_to_references": [], "PlanReferences": []}
new_w, new_r = records.PlanWriter.__call__, records.PlanReferences.__call__
scratch_rec = {}
k = [0]
clk = time.thread_time_ns if len(sys.argv) > 2 and sys.argv[2] == "cpu" else time.perf_counter_ns

def tw(self, w, rec):
    sc = scratch_rec.setdefault("r", rec.copy())
    k[0] += 1
    order = (0, 1) if k[0] % 2 else (1, 0)
    for o in order:
        t0 = clk()
        if o == 0:
            records.walking_to_plan(w, sc)
        else:
            new_w(self, w, rec)
        T["walking_to_plan" if o == 0 else "PlanWriter"].append(clk() - t0)

other = WbcReferences()
def tr(self, rec, st, ref):
    order = (0, 1) if k[0] % 2 else (1, 0)
    for o in order:
        t0 = clk()
        if o == 0:
            records.plan_to_references(rec, st, other)
        else:
            new_r(self, rec, st, ref)
        T["plan_to_references" if o == 0 else "PlanReferences"].append(clk() - t0)
    return ref

records.PlanWriter.__call__, records.PlanReferences.__call__ = tw, tr
sc = with_overrides(scenario("walk"), duration=float(sys.argv[1]))
run_inline_scenario(load_robot(), sc)
for n, v in T.items():
    a = np.asarray(v[len(v) // 5:]) / 1e3
    print(f"{n:20s} n={len(a)} p50 {np.percentile(a, 50):6.1f} us  p99 {np.percentile(a, 99):6.1f} us  mean {a.mean():6.1f}")
