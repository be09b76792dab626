"""One inline push run: python push8.py SHIFT [VX] [FORCE]. Config from $BRUCE_CONFIG_DIR (or config/)."""
import sys
from bruce.config import load_robot
from bruce.sim.settings import load_sim_settings
from bruce.sim.scenario import scenario, with_overrides, parse_push
from bruce.threads.inline import run_inline
from bruce.threads.sim_driver import SimDriverComponent
from bruce.threads.stack import PIPELINE, make_component
r = load_robot(); s = load_sim_settings()
sh = float(sys.argv[1]); vx = float(sys.argv[2]) if len(sys.argv) > 2 else 0.3
F = float(sys.argv[3]) if len(sys.argv) > 3 else 12.0
sc = with_overrides(scenario("push"), vx=vx if vx != 0.3 else None,
                    pushes=[parse_push(f"{2+sh+2*i}:{F}:{a}") for i, a in enumerate([90, -90, 0, 180])])
if vx == 0.0:   # walking in place: the scenario command with zero velocity (with_overrides needs a moving one)
    from dataclasses import replace
    sc = replace(sc, commands=tuple(replace(c, vx=0.0) for c in sc.commands))
drv = SimDriverComponent(r, s, sc); comps = [make_component(n, r) for n in PIPELINE]
run_inline(drv, comps, int(sc.duration / s.control_dt))
m = drv.metrics.summary()
print(f"shift {sh:.2f} vx {vx} F {F} fell {m['fell']} t_fell {m['t_fell']} survived "
      f"{[p['survived'] for p in m['pushes']]} v {m.get('mean_velocity')}", flush=True)
