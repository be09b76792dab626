"""Paired comparison of the full robot and the reduced-order walker on the same campaign samples (issue 23).

Usage: python docs/dev/issue-23-push-compare.py FULL_DIR ROM_DIR  (the --out folders of bruce campaign run of
docs/campaigns-push15.toml and docs/campaigns-push15-rom.toml; a folder still running is read as far as it got)."""
import json, sys, math
from collections import Counter
def rows(p):
    out = {}
    for ln in open(p):
        if ln.strip():
            r = json.loads(ln)
            if r["status"] == "ok":
                out[r["run"]] = r
    return out
full, rom = rows(sys.argv[1] + "/rows.jsonl"), rows(sys.argv[2] + "/rows.jsonl")
common = sorted(set(full) & set(rom))
def wilson(k, n, z=1.959963984540054):
    p = k / n; d = 1 + z*z/n; c = (p + z*z/(2*n)) / d; h = z*math.sqrt(p*(1-p)/n + z*z/(4*n*n)) / d
    return round(100*(c-h), 1), round(100*(c+h), 1)
kf = sum(full[i]["survived"] for i in common); kr = sum(rom[i]["survived"] for i in common); n = len(common)
print(f"paired runs {n}: full {kf}/{n} = {100*kf/n:.1f} % CI {wilson(kf,n)}; rom {kr}/{n} = {100*kr/n:.1f} % CI {wilson(kr,n)}; ratio {kf/kr:.3f}")
print("table (full, rom):", Counter((full[i]["survived"], rom[i]["survived"]) for i in common))
def sector(a):
    a = (a + 22.5) % 360
    return ["fwd 0", "fl 45", "left 90", "bl 135", "back 180", "br 225", "right 270", "fr 315"][int(a // 45)]
print("by push direction: full surv/n, rom surv/n")
for s in ["fwd 0", "fl 45", "left 90", "bl 135", "back 180", "br 225", "right 270", "fr 315"]:
    ids = [i for i in common if sector(full[i]["in.push_angle"]) == s]
    print(f"  {s:10s} n={len(ids):3d} full {sum(full[i]['survived'] for i in ids):3d} rom {sum(rom[i]['survived'] for i in ids):3d}")
print("full robot by phase at push (fraction bins) and stance:")
for lo in (0, 0.2, 0.4, 0.6, 0.8):
    ids = [i for i in common if full[i].get("phase.0.fraction") is not None and lo <= full[i]["phase.0.fraction"] < lo + 0.2 + 1e-9]
    print(f"  phase {lo:.1f}-{lo+0.2:.1f} n={len(ids):3d} full {sum(full[i]['survived'] for i in ids):3d} rom {sum(rom[i]['survived'] for i in ids):3d}")
# lateral pushes toward the swing leg vs stance leg side: stance 0 right, 1 left; angle 90 left
print("lateral pushes (60-120 left, 240-300 right) by full-robot stance at push:")
for side, rng in (("left", (60, 120)), ("right", (240, 300))):
    for st in (0, 1, -1, None):
        ids = [i for i in common if rng[0] <= full[i]["in.push_angle"] <= rng[1] and full[i].get("phase.0.stance") == st]
        if ids:
            print(f"  push {side}, stance {st}: n={len(ids)} full {sum(full[i]['survived'] for i in ids)} rom {sum(rom[i]['survived'] for i in ids)}")
fell = [i for i in common if not full[i]["survived"]]
print("full falls:", [(i, round(full[i]["in.push_angle"]), round(full[i]["in.push_time"], 2), full[i].get("phase.0.stance"), None if full[i].get("phase.0.fraction") is None else round(full[i]["phase.0.fraction"], 2), round(full[i]["sim.t_fell"] - full[i]["in.push_time"], 2), rom[i]["survived"]) for i in fell])
