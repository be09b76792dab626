"""Thread CPU per call [us] of the sim driver's publication (SimDriverComponent._publish) in an inline walk."""
import sys, time
import numpy as np
from bruce.config import load_robot
from bruce.sim.scenario import scenario, with_overrides
from bruce.threads import sim_driver
from bruce.threads.simrun import run_inline_scenario
T = []
orig = sim_driver.SimDriverComponent._publish
def timed(self, tick):
    t0 = time.thread_time_ns(); out = orig(self, tick); T.append(time.thread_time_ns() - t0); return out
sim_driver.SimDriverComponent._publish = timed
run_inline_scenario(load_robot(), with_overrides(scenario("walk"), duration=float(sys.argv[1])))
a = np.asarray(T[len(T) // 5:]) / 1e3
print(f"_publish n={len(a)} p50 {np.percentile(a, 50):.1f} us p99 {np.percentile(a, 99):.1f} us mean {a.mean():.1f}")
