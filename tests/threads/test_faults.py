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
    sc = with_overrides(scenario("walk"), duration=1.8)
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
    assert len(children) == 5  # driver, estimation, high level, low level, and the janitor (bruce.threads.janitor)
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


def test_nan_state_takes_the_fallback_and_the_robot_stays_up(robot):
    """A numerically broken estimator (NaN state for 20 ms while walking): the planner keeps its last valid plan and
    the WBC takes its fallback, both counted; no NaN reaches the actuators and BRUCE stays up."""
    from bruce.threads.simrun import run_inline_scenario

    drv, s = run_inline_scenario(robot, with_overrides(scenario("walk"), duration=3.0),
                                 corrupt={"estimation": [(1.5, 0.02)]})
    assert not s["fell"]
    assert s["controller"]["fallback_ticks"] >= 10 and s["controller"]["planner_failures"] >= 10
    assert s["controller"]["safety_stop"] == 0


def test_stuck_foot_switch_is_detected_and_walking_stops(robot):
    from bruce.sim.scenario import parse_sensor_fault
    from bruce.threads.simrun import run_inline_scenario

    sc = with_overrides(scenario("walk"), duration=4.0, sensor_faults=[parse_sensor_fault("switch_stuck@2:toe_l")])
    drv, s = run_inline_scenario(robot, sc)
    assert "toe_l stuck closed" in s["sensor_faults"]
    assert not s["fell"]
    log = drv.log.arrays()
    late = log["t"] > 3.0
    assert (log["stance_plan"][late] == -1).all()       # back in double support: walking stopped


def test_imu_stop_is_detected_then_damped(robot):
    from bruce.sim.scenario import parse_sensor_fault
    from bruce.threads.simrun import run_inline_scenario

    sc = with_overrides(scenario("walk"), duration=3.0, sensor_faults=[parse_sensor_fault("imu_stop@1.5")])
    drv, s = run_inline_scenario(robot, sc)
    assert s["sensor_faults"] == "IMU frames stopped"
    log = drv.log.arrays()
    damped = log["t"][log["damping"]]
    assert damped.size and damped[damped > 1.5].min() <= 1.5 + 0.5 + 0.05   # damping within imu_damp_s (+ margin)


def test_bad_user_commands_are_rejected_and_nothing_is_written(cli):
    ns = f"badcmd{os.getpid()}"
    from bruce.shm import Segment
    from bruce.shm.schemas import USER

    seg = Segment.create("user", USER, namespace=ns)
    rec = USER.zeros()
    rec["vx"] = 0.1
    seg.write(rec)
    seg.close(unlink=False)
    try:
        for bad in ("vx=nan", "vx=inf", "vx=9", "nosuch=1", "vy=abc"):
            r = cli("shm", "set", "user", bad, "--robot", ns)
            assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (bad, r.stderr)
        r2 = Segment.attach("user", USER, namespace=ns)
        assert float(r2.read()[0]["vx"]) == 0.1          # the last valid command is kept
        r2.close()
    finally:
        import posix_ipc

        posix_ipc.unlink_shared_memory(f"/bruce.{ns}.user")
