"""``bruce launch robot --emulated``: the stack's processes with the lockstep HIL driver (real protocol path)."""

from __future__ import annotations

import json
import os


def test_launch_robot_emulated_walks_with_faults(cli):
    r = cli("launch", "robot", "--emulated", "--duration", "3", "--vx", "0.2", "--inject", "corrupt:0.003",
            "--inject", "drop:0.01", "--json", "--robot", f"hwl{os.getpid()}", timeout=900)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["fell"] is False and out["duration_s"] == 3.0 and out["emulated"] is True
    h = out["hw_faults"]
    assert h["state_at_end_of_run"] == "run" and h["state"] == "damped"  # ran, then ended in damping
    inj = h["injected"]["bear"]
    assert inj["corrupt"] > 0 and inj["drop"] > 0
    bus = h["actuators"]["bus"]
    assert bus["checksum_errors"] + bus["garbage_bytes"] > 0 and bus["retries"] > 0
    assert not [n for n in os.listdir("/dev/shm") if f"hwl{os.getpid()}" in n]


def test_launch_robot_bad_input(cli):
    for args in (("launch", "robot", "--inject", "corrupt:0.1"),  # inject without --emulated
                 ("launch", "robot", "--emulated", "--inject", "nope:1", "--duration", "1"),
                 ("launch", "robot", "--runner", "lockstep")):
        r = cli(*args)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)
