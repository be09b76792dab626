"""Issue 23, realistic sim: every scenario test's run through ``bruce sim --runner inline --json`` with
``--realism off`` and ``--realism on``, checked against that test's own pass criteria.

Usage: ``python docs/dev/issue-23-realism-measure.py [on|off|both] [NAME ...]`` (prints one table row per run).
"""

from __future__ import annotations

import json
import subprocess
import sys


def _v(s, i):
    return s["mean_velocity"][i]


def _pushes_ok(s):
    return all(p["applied"] and p["survived"] for p in s["pushes"])


P2 = ["--push", "3.0:8:90", "--push", "6.0:8:0"]
# name: (CLI arguments, the scenario test's criteria)
RUNS = {
    "stand": (["--scenario", "stand"], lambda s: s["max_tilt_deg"] < 5 and s["distance_m"] < 0.05),
    "walk": (["--scenario", "walk"], lambda s: abs(_v(s, 0) - 0.3) <= 0.06 and abs(_v(s, 1)) < 0.05
             and s["steps"] > 30),
    "push": (["--scenario", "push"], _pushes_ok),
    "backward": (["--scenario", "backward", "--duration", "8"],
                 lambda s: abs(_v(s, 0) + 0.2) <= 0.04 and abs(_v(s, 1)) < 0.05 and abs(_v(s, 2)) < 0.05),
    "sideways": (["--scenario", "sideways", "--duration", "4.5"], lambda s: _v(s, 1) > 0.03),
    "turn": (["--scenario", "turn", "--duration", "4.5"], lambda s: _v(s, 2) > 0.03),
    "slats": (["--scenario", "slats", "--duration", "6"], lambda s: s["distance_m"] > 1.0),
    "demo": (["--scenario", "demo"], _pushes_ok),
    "transition": (["--scenario", "transition"], lambda s: _v(s, 0) > 0.2),
    "run": (["--scenario", "march", "--gait", "run", "--vx", "0.3", "--duration", "10", *P2],
            lambda s: _pushes_ok(s) and abs(_v(s, 0) - 0.3) <= 0.075 and s["flight_fraction"] > 0.1),
    "hop2": (["--scenario", "march", "--gait", "hop2", "--duration", "10", *P2],
             lambda s: _pushes_ok(s) and s["flight_fraction"] > 0.1 and abs(_v(s, 0)) < 0.1 and abs(_v(s, 1)) < 0.05),
    "hop1": (["--scenario", "march", "--gait", "hop1", "--duration", "10"],
             lambda s: s["flight_fraction"] > 0.1 and (_v(s, 0) ** 2 + _v(s, 1) ** 2) ** 0.5 < 0.06),
    "hop1-push": (["--scenario", "march", "--gait", "hop1", "--duration", "10", *P2],
                  lambda s: _pushes_ok(s) and s["flight_fraction"] > 0.1),
    "hop1-fwd": (["--scenario", "march", "--gait", "hop1", "--vx", "0.1", "--duration", "10"],
                 lambda s: s["flight_fraction"] > 0.1 and 0.04 < _v(s, 0) < 0.15 and abs(_v(s, 1)) < 0.05),
    "hop1-fwd-push": (["--scenario", "march", "--gait", "hop1", "--vx", "0.1", "--duration", "10", *P2],
                      lambda s: _pushes_ok(s) and s["flight_fraction"] > 0.1),
    "dance": (["--scenario", "march", "--gait", "dance", "--duration", "8"],
              lambda s: abs(_v(s, 0)) < 0.08 and abs(_v(s, 1)) < 0.05),
    "soft": (["--scenario", "walk", "--vx", "0.2", "--duration", "8", "--terrain", "soft"],
             lambda s: abs(_v(s, 0) - 0.2) <= 0.04 and abs(_v(s, 1)) < 0.05),
    "rough": (["--scenario", "walk", "--vx", "0.2", "--duration", "8", "--terrain", "rough"],
              lambda s: abs(_v(s, 0) - 0.2) <= 0.04),
    "sliding": (["--scenario", "walk", "--vx", "0.2", "--duration", "8", "--terrain", "sliding"],
                lambda s: abs(_v(s, 0) - 0.2) <= 0.04),
    "seesaw": (["--scenario", "seesaw", "--duration", "6"], lambda s: True),
    "openloop": (["--scenario", "openloop"], lambda s: True),
}


def run(name: str, realism: str) -> dict:
    args, ok = RUNS[name]
    r = subprocess.run([sys.executable, "-m", "bruce.cli.main", "sim", "--runner", "inline", "--json",
                        "--realism", realism, *args], capture_output=True, text=True, check=False)
    if not r.stdout.strip():
        raise SystemExit(f"{name} {realism}: {r.stderr.strip().splitlines()[-1:]}")
    s = json.loads(r.stdout)
    s["pass"] = not s["fell"] and ok(s)
    return s


def main() -> None:
    which = sys.argv[1] if len(sys.argv) > 1 else "both"
    names = sys.argv[2:] or list(RUNS)
    modes = ("off", "on") if which == "both" else (which,)
    print("| run | realism | pass | fell at | vx, vy, yaw rate | flight | pushes | max tilt |")
    print("|---|---|---|---|---|---|---|---|")
    for n in names:
        for m in modes:
            s = run(n, m)
            v = ", ".join(f"{x:+.3f}" for x in s["mean_velocity"])
            pu = f"{sum(p['survived'] for p in s['pushes'])}/{len(s['pushes'])}" if s["pushes"] else "-"
            fell = f"{s['t_fell']:.2f} s" if s["fell"] else "-"
            print(f"| {n} | {m} | {'yes' if s['pass'] else 'NO'} | {fell} | {v} | {s['flight_fraction']:.3f} | {pu} | "
                  f"{s['max_tilt_deg']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
