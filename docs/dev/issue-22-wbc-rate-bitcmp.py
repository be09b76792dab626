"""``python docs/dev/issue-22-wbc-rate-bitcmp.py walk:3 push:4 transition:5 march:3:run march:3:hop1``.

Every tick of inline runs: PlanWriter == walking_to_plan and PlanReferences == plan_to_references, bit for bit."""
import sys
import numpy as np
from dataclasses import fields
from bruce.config import load_robot
from bruce.sim.scenario import scenario, with_overrides
from bruce.control.wbc import WbcReferences
from bruce.threads import records
from bruce.threads.simrun import run_inline_scenario

n = {"w": 0, "r": 0, "flight": 0}
new_w, new_r = records.PlanWriter.__call__, records.PlanReferences.__call__

def chk_w(self, w, rec):
    scratch = rec.copy()
    records.walking_to_plan(w, scratch)
    new_w(self, w, rec)
    assert rec.tobytes() == scratch.tobytes(), "plan record differs"
    n["w"] += 1

def refbytes(ref):
    return [(f.name, np.asarray(getattr(ref, f.name)).tobytes()) for f in fields(ref)]

def chk_r(self, rec, st, ref):
    other = WbcReferences()
    records.plan_to_references(rec, st, other)
    out = new_r(self, rec, st, ref)
    assert refbytes(out) == refbytes(other), [a for a, b in zip(refbytes(out), refbytes(other)) if a != b][:2]
    n["r"] += 1
    n["flight"] += int(ref.phase == 3)
    return out

records.PlanWriter.__call__, records.PlanReferences.__call__ = chk_w, chk_r
robot = load_robot()
for spec in sys.argv[1:]:
    name, dur = spec.split(":")[:2]
    sc = with_overrides(scenario(name), duration=float(dur))
    gait = spec.split(":")[2] if spec.count(":") == 2 else "walk"      # NAME:SECONDS[:GAIT]
    _, s = run_inline_scenario(robot, sc, gait=gait)
    print(spec, "ok", dict(n), "fell", s["fell"])
