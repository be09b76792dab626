import sys, json, numpy as np
from bruce.config import load_robot
from bruce.sim.settings import load_sim_settings
from bruce.sim.scenario import scenario, with_overrides, parse_push
from bruce.threads.inline import run_inline
from bruce.threads.sim_driver import SimDriverComponent
from bruce.threads.stack import PIPELINE, make_component
from bruce.control.walking import WalkingController
from bruce.control.dcm.params import load_gait
r=load_robot(); s=load_sim_settings()
ov=json.loads(sys.argv[1]); sh=float(sys.argv[2]); F=float(sys.argv[3]) if len(sys.argv)>3 else 12
sc=with_overrides(scenario("push"), pushes=[parse_push(f"{2+sh+2*i}:{F}:{a}") for i,a in enumerate([90,-90,0,180])])
drv=SimDriverComponent(r,s,sc); comps=[make_component(n,r) for n in PIPELINE]
g=load_gait("bruce.walk").with_overrides(**{k:tuple(v) if isinstance(v,list) else v for k,v in ov.items()})
comps[1].walk=WalkingController(g, a5=r.kin.a5)
run_inline(drv,comps,int(sc.duration/s.control_dt))
m=drv.metrics.summary()
print(ov, sh, F, "fell", m["fell"], m["t_fell"], [p["survived"] for p in m["pushes"]])
