"""``python docs/dev/issue-22-wbc-rate-cap.py walk:4 demo:12 ... walk:2:walk:1000`` (NAME:SECONDS[:GAIT[:WBC_RATE]]), in each tree.

Inline runs: the summary outside timing and a hash of every trajectory-log array, per scenario."""
import hashlib, json, sys
import numpy as np
from bruce.config import load_robot
from bruce.sim.scenario import scenario, with_overrides
from bruce.threads.simrun import run_inline_scenario
from bruce.threads.stack import stack_rates
robot = load_robot()
for spec in sys.argv[1:]:
    p = spec.split(":")
    name, dur, gait = p[0], float(p[1]), (p[2] if len(p) > 2 else "walk")
    rate = int(p[3]) if len(p) > 3 else None
    sc = with_overrides(scenario(name), duration=dur)
    drv, s = run_inline_scenario(robot, sc, gait=gait, rates=stack_rates(rate) if rate else None)
    s.pop("timing")
    h = hashlib.sha256()
    for k, v in sorted(drv.log.arrays().items()):
        h.update(k.encode()); h.update(np.ascontiguousarray(v).tobytes())
    print(spec, hashlib.sha256(json.dumps(s, sort_keys=True).encode()).hexdigest()[:16], h.hexdigest()[:16], flush=True)
