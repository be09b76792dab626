"""The orchestrator's process hygiene (issue 19, "Processes"): each test repeats an attack on the launcher.

- a ``bruce/`` package in the operator's working directory is never imported by a child process;
- the run folder (``/tmp/bruce-run-*``) is removed unless ``--keep-run-dir``;
- a double Ctrl-C leaves no segment and says what it removed truthfully;
- SIGKILL of the supervisor at any point of the start-up leaves no child and no segment behind.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bruce.errors import UserError
from bruce.threads.loop import removes_own_outputs

BRUCE = shutil.which("bruce") or str(Path(sys.executable).parent / "bruce")


def _ns_files(ns: str) -> list[str]:
    return [f for f in os.listdir("/dev/shm") if f.startswith(f"bruce.{ns}.")]


def _procs_of(ns: str) -> list[int]:
    """Live (non-zombie) processes whose command line names namespace ``ns``."""
    out = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            cmd = Path(f"/proc/{d}/cmdline").read_bytes().split(b"\0")
            state = Path(f"/proc/{d}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if ns.encode() in cmd and state != "Z":
            out.append(int(d))
    return out


def _wait_gone(ns: str, guard_s: float = 30.0) -> list[int]:
    """Hang guard only: poll until no process of ``ns`` is left (or the guard expires)."""
    end = time.monotonic() + guard_s
    left = _procs_of(ns)
    while left and time.monotonic() < end:
        time.sleep(0.05)
        left = _procs_of(ns)
    return left


def test_operator_cwd_package_is_never_imported_and_the_run_folder_goes(tmp_path):
    evil = tmp_path / "cwd"
    (evil / "bruce").mkdir(parents=True)
    marker = tmp_path / "pwned"
    (evil / "bruce" / "__init__.py").write_text(f"open({str(marker)!r}, 'w').write('imported')\n")
    tmp = tmp_path / "tmp"
    tmp.mkdir()
    env = dict(os.environ, TMPDIR=str(tmp))
    ns = f"cwd{os.getpid()}"
    r = subprocess.run([BRUCE, "sim", "--runner", "lockstep", "--scenario", "stand", "--duration", "0.2", "--json",
                        "--robot", ns], cwd=evil, env=env, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    assert not marker.exists(), "a child imported the operator's bruce/ package"
    assert json.loads(r.stdout)["duration_s"] == pytest.approx(0.2)
    assert list(tmp.glob("bruce-run-*")) == [] and _ns_files(ns) == []
    r = subprocess.run([BRUCE, "sim", "--runner", "lockstep", "--scenario", "stand", "--duration", "0.2", "--json",
                        "--robot", ns, "--keep-run-dir"], cwd=evil, env=env, capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    kept = json.loads(r.stdout)["run_dir"]
    assert Path(kept).parent == tmp and (Path(kept) / "result.json").exists()
    shutil.rmtree(kept)


def test_double_ctrl_c_leaks_nothing_and_says_the_truth():
    ns = f"dctrlc{os.getpid()}"
    p = subprocess.Popen([BRUCE, "launch", "sim", "--runner", "lockstep", "--robot", ns], stderr=subprocess.PIPE,
                         stdout=subprocess.DEVNULL, text=True, start_new_session=True, cwd="/")
    try:
        line = ""
        end = time.monotonic() + 300
        while "stack running" not in line and time.monotonic() < end:
            line = p.stderr.readline()
            assert line or p.poll() is None, "launch exited before the stack ran"
        os.killpg(p.pid, signal.SIGINT)          # what the terminal does: the whole process group
        time.sleep(0.05)
        os.killpg(p.pid, signal.SIGINT)
        rest = p.stderr.read()
        p.wait(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert _ns_files(ns) == []
    assert "Traceback" not in rest, rest[-2000:]
    assert "every segment was removed" in rest.strip().splitlines()[-1]
    assert _wait_gone(ns) == []


@pytest.mark.parametrize("delay_s", [0.5, 3.0, 8.0])
def test_supervisor_killed_at_any_point_of_start_up_leaves_nothing(delay_s):
    """SIGKILL during imports, spawning, children's warm-up / attach waits. (The supervisor of a running stack killed:
    tests/threads/test_faults.py::test_killing_the_supervisor_stops_everything_and_restart_is_clean.)"""
    ns = f"sk{int(delay_s * 10)}x{os.getpid()}"
    p = subprocess.Popen([BRUCE, "launch", "sim", "--runner", "realtime", "--robot", ns],
                         stderr=subprocess.DEVNULL, stdout=subprocess.DEVNULL, start_new_session=True, cwd="/")
    time.sleep(delay_s)
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    assert _wait_gone(ns) == [], "a child outlived the supervisor"
    end = time.monotonic() + 10.0       # hang guard: the driver removes the supervisor's segments on its way out
    while _ns_files(ns) and time.monotonic() < end:
        time.sleep(0.05)
    assert _ns_files(ns) == []


def _wait_line(p: subprocess.Popen, text: str, guard_s: float = 300.0) -> str:
    """Read the child's stderr until a line holding ``text`` (hang guard only)."""
    end = time.monotonic() + guard_s
    line = ""
    while text not in line and time.monotonic() < end:
        line = p.stderr.readline()
        assert line or p.poll() is None, f"exited before {text!r}"
    return line


def _ls(ns: str) -> dict:
    r = subprocess.run([BRUCE, "shm", "ls", "--robot", ns, "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_launch_robot_emulated_bringup_reaches_the_driver_and_shows_in_shm_ls():
    """#19 bring-up mode: `bruce launch robot --bringup` reaches the (here HIL) hardware driver, whose torque limits
    are scaled by [health] bringup_torque_scale, and `bruce shm ls` says so while it runs."""
    ns = f"bring{os.getpid()}"
    p = subprocess.Popen([BRUCE, "launch", "robot", "--emulated", "--bringup", "--robot", ns],
                         stderr=subprocess.PIPE, stdout=subprocess.DEVNULL, text=True, start_new_session=True, cwd="/")
    try:
        assert "BRING-UP MODE" in _wait_line(p, "running in namespace")
        end = time.monotonic() + 60.0      # hang guard: the driver's first hw_health record follows its first tick
        ls = _ls(ns)
        while not (ls.get("hardware") or {}).get("torque_scale") and time.monotonic() < end:
            time.sleep(0.2)
            ls = _ls(ns)
        human = subprocess.run([BRUCE, "shm", "ls", "--robot", ns], capture_output=True, text=True, timeout=120)
        os.killpg(p.pid, signal.SIGINT)
        rest = p.stderr.read()
        p.wait(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    hw = ls.get("hardware")
    assert hw is not None and hw["bringup"] and hw["torque_scale"] == pytest.approx(0.2), ls
    assert "BRING-UP MODE: torque limits x0.20" in human.stdout, human.stdout
    assert "Traceback" not in rest, rest[-2000:]
    assert _ns_files(ns) == [] and _wait_gone(ns) == []


def test_bringup_is_a_hardware_driver_mode_only():
    from bruce.errors import UserError
    from bruce.threads.supervisor import StackSpec

    with pytest.raises(UserError, match="bring-up"):
        StackSpec("x", driver="sim", bringup=True).check()


def _pid_of(*words: str) -> int | None:
    """A live process whose command line holds every one of ``words``."""
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                cmd = Path(f"/proc/{d}/cmdline").read_bytes().decode(errors="replace")
            except OSError:
                continue
            if all(w in cmd for w in words):
                return int(d)
    return None


def test_a_recorder_failing_mid_run_is_a_named_live_fault_of_the_stack(tmp_path):
    """Attack (#19): the disk fills up under a recording stack. Here the recorder's own file size limit
    (RLIMIT_FSIZE, set on the running recorder process with prlimit) makes its next write fail with EFBIG, as a full
    disk fails it with ENOSPC. The supervisor names the fault live (supervisor segment, `bruce shm ls`), the stack
    keeps running, and the run summary lists it in `faults` and `record.failed`."""
    import resource
    import threading

    from bruce.sim.scenario import scenario, with_overrides
    from bruce.threads.supervisor import StackSpec, Supervisor

    ns = f"recf{os.getpid()}"
    path = tmp_path / "run.mcap"
    seen: dict = {}

    def attack(ns: str) -> None:
        def go() -> None:
            try:
                pid = _pid_of("bruce.log.recorder", ns)
                seen["pid"] = pid
                size = path.stat().st_size
                resource.prlimit(pid, resource.RLIMIT_FSIZE, (size, size))
                end = time.monotonic() + 120.0          # hang guard only
                while time.monotonic() < end:
                    ls = _ls(ns)
                    if any(f["process"] == "recorder" for f in ls.get("stack", {}).get("faults", [])):
                        seen["ls"] = ls
                        seen["text"] = subprocess.run([BRUCE, "shm", "ls", "--robot", ns], capture_output=True,
                                                      text=True, timeout=120).stdout
                        break
                    time.sleep(0.2)
            finally:
                os.kill(os.getpid(), signal.SIGINT)   # the operator's Ctrl-C ends the run

        threading.Thread(target=go, daemon=True).start()

    res = Supervisor.run(StackSpec(ns, with_overrides(scenario("stand"), duration=600.0), "lockstep",
                                   record=str(path), on_running=attack))
    assert seen.get("pid"), "no recorder process found"
    assert "ls" in seen, "bruce shm ls never showed the recorder fault"
    stack = seen["ls"]["stack"]
    assert stack["state"] == "running"                    # reported, not acted on: the robot keeps its control
    f = next(f for f in stack["faults"] if f["process"] == "recorder")
    assert f["kind"] == "recorder" and "too large" in f["text"], f
    assert "FAULT recorder: recorder" in seen["text"], seen["text"]
    assert res.interrupted
    faults = [f for f in res.summary["faults"] if f["process"] == "recorder"]
    assert len(faults) == 1 and "File too large" in faults[0]["reason"], res.summary["faults"]
    assert "File too large" in res.summary["record"]["failed"]
    assert _ns_files(ns) == []


@pytest.mark.parametrize("held", ["state", "user"])
def test_a_failed_launch_removes_only_its_own_segments(held):
    """Attack (#19): a launch into a namespace where another live process writes a segment the stack needs (a
    second stack's estimation writing ``state``; a ``bruce shm set``/teleop writer holding ``user``) fails, and its
    clean-up used to unlink every segment of the namespace, the other writer's included (its readers then read a
    dead file). Now the failed launch removes what it created and nothing else: the other writer's segment is still
    its, on the blackboard, and written."""
    from bruce.sim.scenario import scenario, with_overrides
    from bruce.threads.supervisor import StackSpec, Supervisor

    ns = f"own{held}{os.getpid()}"
    code = ("import sys\nfrom bruce.shm import Segment\nfrom bruce.shm.schemas import SCHEMAS\n"
            f"seg = Segment.create({held!r}, SCHEMAS[{held!r}], namespace={ns!r})\n"
            "seg.write(SCHEMAS[seg.name].zeros())\nprint('ready', flush=True)\n"
            "for line in sys.stdin:\n"
            "    seg.verify()\n    print('written', seg.write(SCHEMAS[seg.name].zeros()), flush=True)\n")
    other = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             text=True, cwd="/")
    try:
        assert other.stdout.readline().strip() == "ready"
        ino = os.stat(f"/dev/shm/bruce.{ns}.{held}").st_ino
        spec = StackSpec(ns, with_overrides(scenario("stand"), duration=0.5) if held == "state" else None,
                         "lockstep")
        with pytest.raises((RuntimeError, UserError)) as e:
            Supervisor.run(spec)
        assert held in str(e.value) or "start-up" in str(e.value), e.value
        assert _ns_files(ns) == [f"bruce.{ns}.{held}"]        # the launch's own segments are gone, not the other's
        assert os.stat(f"/dev/shm/bruce.{ns}.{held}").st_ino == ino
        other.stdin.write("write\n")
        other.stdin.flush()
        assert other.stdout.readline().startswith("written"), "the other writer lost its segment"
    finally:
        other.kill()
        other.wait()
        subprocess.run([BRUCE, "shm", "reset", "--robot", ns], capture_output=True, timeout=60)
    assert _wait_gone(ns) == []


def test_loop_health_verifies_its_segments_on_the_stack_clock(tmp_path):
    """The loops' segment check runs every VERIFY_EVERY_NS of stack time (the same ticks in every lockstep run), not
    every tick: a segment replaced under the loop is the SEGMENT fault at the first check after it."""
    import posix_ipc

    from bruce.config import load_runtime
    from bruce.shm import Segment
    from bruce.shm.schemas import SCHEMAS
    from bruce.threads.loop import VERIFY_EVERY_NS, LoopHealth
    from bruce.threads.overrun import FaultKind

    ns = f"lhv{os.getpid()}"
    seg = Segment.create("state", SCHEMAS["state"], namespace=ns)
    health = LoopHealth("estimation", 500.0, load_runtime(), ns, judge=False)
    impostor = None
    try:
        health.watch([seg])
        dt = 2_000_000
        t_replace = VERIFY_EVERY_NS + 10 * dt          # between two checks
        fault_tick = None
        for k in range(int(3 * VERIFY_EVERY_NS / dt)):
            t = k * dt
            if t == t_replace:
                posix_ipc.unlink_shared_memory(f"/bruce.{ns}.state")
                impostor = Segment.create("state", SCHEMAS["state"], namespace=ns)   # same uid, same schema
            health.account(0, 1000, k, t)
            if health.fault != FaultKind.NONE and fault_tick is None:
                fault_tick = k
        assert health.fault == FaultKind.SEGMENT and health.fault_text == "segment state replaced/removed"
        assert fault_tick * dt == 2 * VERIFY_EVERY_NS and health.fault_t_ns == 2 * VERIFY_EVERY_NS
    finally:
        health.close()
        seg.close()
        if impostor is not None:
            impostor.close(unlink=True)
    assert _ns_files(ns) == []


def test_a_segment_replaced_under_a_running_stack_is_a_named_fault_and_the_stack_damps():
    """Attack (#19): a process of the same uid unlinks ``command_joints`` and creates its own (same schema, a
    well-formed record): the low level and the driver keep their old mapping and nobody noticed. Now the loops'
    periodic Segment.verify names it (the SEGMENT fault) and the driver damps."""
    import posix_ipc

    from bruce.shm import Segment
    from bruce.shm.schemas import SCHEMAS
    from bruce.sim.scenario import scenario, with_overrides
    from bruce.threads.supervisor import StackSpec, Supervisor

    ns = f"repl{os.getpid()}"
    held: list = []

    def replace(ns: str) -> None:
        posix_ipc.unlink_shared_memory(f"/bruce.{ns}.command_joints")
        imp = Segment.create("command_joints", SCHEMAS["command_joints"], namespace=ns)
        imp.write(SCHEMAS["command_joints"].zeros())
        held.append(imp)

    try:
        res = Supervisor.run(StackSpec(ns, with_overrides(scenario("stand"), duration=1.5), "lockstep",
                                       on_running=replace))
    finally:
        for s in held:
            s.close()
    s = res.summary
    seg = [f for f in s["faults"] if f["kind"] == "segment"]
    assert seg and all(f["reason"] == "segment command_joints replaced/removed" for f in seg), s["faults"]
    assert {f["process"] for f in seg} <= {"low_level", "driver"}
    assert s["safe"] is not None and s["safe"]["damping_t"] is not None, s["safe"]
    assert s["safe"]["damping_t"] <= min(f["t"] for f in seg) + 0.6      # at the next check or the verdict
    assert _ns_files(ns) == []


def test_a_chmod_of_a_live_segment_is_a_named_fault_in_shm_ls():
    """Attack (#19): ``chmod 0644`` of the stack's ``user`` segment (now readable by every user) under a running
    stack. The reader's check names it: `bruce shm ls` shows the SEGMENT fault of the high level, the stack is in
    FAULT (the verdict: damping), and Ctrl-C still stops everything cleanly."""
    from bruce.shm import Segment
    from bruce.shm.schemas import SCHEMAS

    ns = f"chm{os.getpid()}"
    p = subprocess.Popen([BRUCE, "launch", "sim", "--runner", "lockstep", "--robot", ns], stderr=subprocess.PIPE,
                         stdout=subprocess.DEVNULL, text=True, start_new_session=True, cwd="/")
    try:
        _wait_line(p, "stack running")
        os.chmod(f"/dev/shm/bruce.{ns}.user", 0o644)
        end = time.monotonic() + 60.0       # hang guard only
        stack: dict = {}
        while time.monotonic() < end and not any(f["kind"] == "segment" for f in stack.get("faults", [])):
            time.sleep(0.2)
            stack = _ls(ns).get("stack", {})
        human = subprocess.run([BRUCE, "shm", "ls", "--robot", ns], capture_output=True, text=True, timeout=120)
        sup = Segment.attach("supervisor", SCHEMAS["supervisor"], namespace=ns)
        damp = int(sup.read()[0]["damp"])      # the verdict every actuator path reads (the hardware driver too)
        sup.close()
        os.killpg(p.pid, signal.SIGINT)
        rest = p.stderr.read()
        p.wait(timeout=120)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert damp == 1
    f = next((f for f in stack.get("faults", []) if f["kind"] == "segment"), None)
    assert f is not None and f["process"] == "high_level" and f["text"] == "segment user owner/mode changed", \
        (stack, rest[-3000:])
    assert stack["state"] == "fault"
    assert "segment user owner/mode changed" in human.stdout, human.stdout
    assert "Traceback" not in rest, rest[-2000:]
    assert _ns_files(ns) == [] and _wait_gone(ns) == []


def test_the_clean_up_of_a_failed_launch_removes_what_it_created_and_keeps_another_writers():
    """The clean-up path itself (a writer that appears during the start-up is not refused up front): a launch that
    never ran removes the segments it created, also those it closed (``user``: a closed writer leaves no pid), and
    keeps the segment another live process created meanwhile, and a stale file that was there before it."""
    from bruce.threads.supervisor import Supervisor, _create_user_segment

    ns = f"cln{os.getpid()}"
    code = ("import sys\nfrom bruce.shm import Segment\nfrom bruce.shm.schemas import SCHEMAS\n"
            f"seg = Segment.create('plan', SCHEMAS['plan'], namespace={ns!r})\n"
            "seg.write(SCHEMAS['plan'].zeros())\nprint('ready', flush=True)\nsys.stdin.readline()\n")
    from bruce.shm import Segment
    from bruce.shm.schemas import SCHEMAS

    old = Segment.create("gains", SCHEMAS["gains"], namespace=ns, unlink_on_exit=False)
    old.close(unlink=False)                                 # there before the launch: not the launch's to remove
    sup = Supervisor(ns, "lockstep")
    other = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                             text=True, cwd="/")
    try:
        assert other.stdout.readline().strip() == "ready"
        _create_user_segment(ns)
        assert sorted(_ns_files(ns)) == sorted(f"bruce.{ns}.{n}" for n in ("gains", "plan", "supervisor", "user"))
        left = sup.stop()
        assert left == []
        assert sorted(_ns_files(ns)) == [f"bruce.{ns}.gains", f"bruce.{ns}.plan"]
    finally:
        other.kill()
        other.wait()
        subprocess.run([BRUCE, "shm", "reset", "--robot", ns], capture_output=True, timeout=60)
    assert _ns_files(ns) == []


@pytest.mark.skipif(os.geteuid() != 0, reason="needs root to give a segment file to another uid (chown)")
def test_a_name_held_by_another_user_refuses_the_launch_in_one_line():
    """Attack (#19): another uid pre-created one of the stack's segment names (here ``state``). The launch is refused
    before it creates anything, in one line naming the file and its owner (it was a child's start-up failure and a
    RuntimeError traceback, and the children's segments were left)."""
    from bruce.shm import Segment
    from bruce.shm.schemas import SCHEMAS

    ns = f"fgn{os.getpid()}"
    s = Segment.create("state", SCHEMAS["state"], namespace=ns, unlink_on_exit=False)
    s.close(unlink=False)
    path = f"/dev/shm/bruce.{ns}.state"
    os.chown(path, 65534, -1)
    try:
        r = subprocess.run([BRUCE, "launch", "sim", "--runner", "lockstep", "--duration", "0.2", "--robot", ns],
                           capture_output=True, text=True, timeout=300, cwd="/")
        assert r.returncode == 2 and "Traceback" not in r.stderr, r.stderr[-2000:]
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and path in lines[0] and "uid 65534" in lines[0], lines
        assert _ns_files(ns) == [f"bruce.{ns}.state"]
    finally:
        os.unlink(path)


def test_a_supervised_process_leaves_its_outputs_to_the_supervisor():
    """The driver ended its clock and removed its outputs while a control loop finished that last tick, whose check
    then named a segment fault at the run's end time. A supervised process leaves its outputs (the supervisor
    removes the namespace after every process stopped); only a dead supervisor leaves the clean-up to the children
    (its SIGKILL mid-run: tests/threads/test_faults.py), and after a segment fault the outputs always stay."""
    assert not removes_own_outputs(supervised=True, gone=False, seg_fault=False)
    assert removes_own_outputs(supervised=True, gone=True, seg_fault=False)
    assert removes_own_outputs(supervised=False, gone=False, seg_fault=False)
    assert not removes_own_outputs(supervised=True, gone=True, seg_fault=True)
    assert not removes_own_outputs(supervised=False, gone=False, seg_fault=True)
