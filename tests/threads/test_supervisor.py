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


@pytest.mark.parametrize("delay_s", [0.5, 3.0, 8.0, 20.0])
def test_supervisor_killed_at_any_point_of_start_up_leaves_nothing(delay_s):
    """SIGKILL during imports, spawning, children's warm-up / attach waits, or the running stack."""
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
