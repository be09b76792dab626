"""Real-time hygiene: what is asked for from config/runtime.toml, and the one line when the OS refuses it."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from bruce.config import load_runtime, parse_runtime, load_toml
from bruce.errors import ConfigError

_CHILD = """
import os, resource, sys
from bruce.config import load_runtime
from bruce.threads.rt import apply_realtime
if sys.argv[1] == "nobody":
    os.setgid(65534); os.setuid(65534)          # no CAP_SYS_NICE, no CAP_IPC_LOCK any more
resource.setrlimit(resource.RLIMIT_RTPRIO, (0, 0))
resource.setrlimit(resource.RLIMIT_MEMLOCK, (0, 0))
h = apply_realtime("low_level", load_runtime())
print(h.policy, h.priority, int(h.mlocked), os.sched_getscheduler(0) & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO)
"""


def _run_child(mode: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", _CHILD, mode], capture_output=True, text=True, timeout=120,
                          cwd="/")


def test_config_priorities_put_the_torque_path_first_and_tools_below_every_loop():
    c = load_runtime()
    p = c.priority
    assert p["driver"] > p["low_level"] > p["estimation"] > p["high_level"]
    assert max(p[t] for t in ("bridge", "recorder", "view", "gains")) < p["high_level"]
    assert p["supervisor"] > p["driver"]
    assert all(set(c.cpus[n]) <= {0, 1} for n in c.cpus)          # the robot PC's two cores


def test_config_is_checked():
    d = load_toml("runtime")
    d["scheduling"]["priority"]["driver"] = 120
    with pytest.raises(ConfigError, match="priority.driver"):
        parse_runtime(d)
    d = load_toml("runtime")
    d["overrun"]["windw"] = 3
    with pytest.raises(ConfigError, match="windw"):
        parse_runtime(d)
    d = load_toml("runtime")
    d["overrun"]["stall_ticks"] = d["overrun"]["late_ticks"] + 1     # one stall would be an overrun by itself
    with pytest.raises(ConfigError, match="stall_ticks"):
        parse_runtime(d)


@pytest.mark.skipif(os.geteuid() != 0, reason="dropping privileges needs root")
def test_refused_priority_and_memory_lock_say_so_in_one_line_and_run():
    r = _run_child("nobody")
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "low_level" in lines[0] and "SCHED_FIFO priority 70" in lines[0] and "locked memory" in lines[0]
    assert r.stdout.split() == ["other", "0", "0", "False"]


@pytest.mark.skipif(os.geteuid() != 0, reason="needs CAP_SYS_NICE to be granted")
def test_granted_priority_is_silent():
    r = _run_child("root")
    assert r.returncode == 0, r.stderr
    assert r.stderr.strip() == ""
    assert r.stdout.split() == ["fifo", "70", "1", "True"]
