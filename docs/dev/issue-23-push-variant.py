"""Re-run some runs of the 15 N push campaign on the full robot, e.g. with a changed configuration (issue 23).

Usage: BRUCE_CONFIG_DIR=<copy of config/ with one key changed> python docs/dev/issue-23-push-variant.py 4,16,22
Prints per run: index, status, error, survived, t_fell, wall seconds.
"""
import sys
from pathlib import Path

from bruce.campaign.run import run_one
from bruce.campaign.spec import load_campaign

c = load_campaign(Path(__file__).resolve().parents[1] / "campaigns-push15.toml")
for i in map(int, sys.argv[1].split(",")):
    r = run_one(i, c.run_seed(i), c.fixed, c.run_inputs(i))
    print(i, r["status"], r.get("error"), r["survived"], r.get("sim.t_fell"), round(r["wall_s"]), flush=True)
