"""Fail safe (issue 9): faults injected into the running process stack end in a safe state, are reported, and
leave nothing behind. Lockstep runner: the fault happens at an exact simulated time, so results are deterministic.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from bruce.sim.scenario import scenario, with_overrides
from bruce.threads.supervisor import run_process_scenario


def _ns_files(ns: str) -> list[str]:
    return [f for f in os.listdir("/dev/shm") if f.startswith(f"bruce.{ns}.")]


@pytest.mark.parametrize("proc,kind", [("low_level", "kill"), ("high_level", "stop"), ("estimation", "kill")])
def test_controller_fault_ends_in_damping_within_deadline(robot, proc, kind):
    ns = f"fault{os.getpid()}{proc[:3]}"
    sc = with_overrides(scenario("walk"), duration=2.5)
    _, s = run_process_scenario(robot, sc, runner="lockstep", robot_name=ns, faults=[(proc, kind, 1.5)])
    assert s["damping_after_ms"] is not None and 0.0 <= s["damping_after_ms"] <= 20.0
    rep = s["fault"]["reported"]
    assert rep and rep[0]["process"] == proc
    assert ("SIGKILL" if kind == "kill" else "SIGSTOP") in rep[0]["reason"]
    assert _ns_files(ns) == []          # no segment of the dead process (or anyone) left behind


def test_fault_injection_is_deterministic(robot):
    sc = with_overrides(scenario("walk"), duration=2.0)
    a = run_process_scenario(robot, sc, runner="lockstep", faults=[("low_level", "kill", 1.2)])[1]
    b = run_process_scenario(robot, sc, runner="lockstep", faults=[("low_level", "kill", 1.2)])[1]
    keys = ("damping_after_ms", "fell", "t_fell", "distance_m", "steps")
    assert {k: a[k] for k in keys} == {k: b[k] for k in keys}


def test_killing_the_supervisor_stops_everything_and_restart_is_clean(tmp_path):
    ns = f"supkill{os.getpid()}"
    env = dict(os.environ)
    cmd = [sys.executable, "-m", "bruce.cli.main", "launch", "sim", "--runner", "realtime", "--robot", ns]
    p = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, env=env)
    line = ""
    deadline = time.monotonic() + 240
    while "stack running" not in line and time.monotonic() < deadline:
        line = p.stderr.readline()
        assert line or p.poll() is None, "launch exited before the stack ran"
    assert "stack running" in line
    children = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout.split()
    assert len(children) == 4
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    deadline = time.monotonic() + 30
    alive = children
    while alive and time.monotonic() < deadline:
        time.sleep(0.2)
        alive = [c for c in children if os.path.exists(f"/proc/{c}") and
                 open(f"/proc/{c}/stat").read().rsplit(")", 1)[1].split()[0] != "Z"]
    assert alive == [], "orphan processes remain"
    assert _ns_files(ns) == []
    # and a new stack starts in the same namespace without manual cleanup
    r = subprocess.run([sys.executable, "-m", "bruce.cli.main", "launch", "sim", "--runner", "lockstep", "--robot", ns,
                        "--duration", "0.5", "--json"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert _ns_files(ns) == []


def test_launch_bad_fault_spec_is_one_line_exit_2(cli):
    r = cli("launch", "sim", "--kill", "nosuch@1")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
    r = cli("launch", "sim", "--kill", "low_level@-1")
    assert r.returncode == 2
