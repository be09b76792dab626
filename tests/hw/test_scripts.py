"""Robot PC scripts: shell syntax, no password anywhere, and the stop script really ends in damping."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

from bruce.hw.bear_emulator import BearChainEmulator

SCRIPTS = Path(__file__).resolve().parents[2] / "scripts"


def test_shell_syntax_and_no_passwords():
    for f in SCRIPTS.iterdir():
        text = f.read_text()
        assert not re.search(r"sudo\s+-S|\|\s*sudo|passwd|PASSWORD=", text), f
        if f.suffix == ".sh":
            assert subprocess.run(["sh", "-n", str(f)]).returncode == 0, f
    rules = (SCRIPTS / "99-bruce.rules").read_text()
    assert 'ATTR{latency_timer}="1"' in rules and "bruce-bear" in rules and "bruce-sense" in rules
    unit = (SCRIPTS / "bruce.service.in").read_text()
    assert "launch robot" in unit and "Restart=no" in unit and "bruce-stop.sh" in unit


def test_stop_script_damps_every_bear(robot):
    ids = list(robot.actuators.ids_right) + list(robot.actuators.ids_left)
    with BearChainEmulator(ids) as emu:
        for i in ids:
            emu.motor(i).stat[0] = 1  # enabled, as if a driver had been running
        env = dict(os.environ, BRUCE_BEAR_PORT=emu.port, BRUCE_PYTHON=sys.executable)
        r = subprocess.run(["sh", str(SCRIPTS / "bruce-stop.sh"), "--no-stop-service"], env=env,
                           capture_output=True, text=True, timeout=120)
        assert r.returncode == 0, r.stderr
        t_end = time.monotonic() + 5
        while time.monotonic() < t_end and not all(emu.motor(i).torque_enable == 3 for i in ids):
            time.sleep(0.01)
        assert all(emu.motor(i).torque_enable == 3 for i in ids)
    env = dict(os.environ, BRUCE_BEAR_PORT="/dev/nonexistent-bruce", BRUCE_PYTHON=sys.executable)
    r = subprocess.run(["sh", str(SCRIPTS / "bruce-stop.sh"), "--no-stop-service"], env=env, capture_output=True,
                       text=True, timeout=120)
    assert r.returncode != 0 and "E-STOP" in r.stderr
