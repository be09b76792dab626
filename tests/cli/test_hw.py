"""``bruce hw`` commands against the emulators (subprocesses, like a user runs them)."""

from __future__ import annotations

import json
import os


def test_selftest_emulated_json(cli):
    r = cli("hw", "selftest", "--emulated", "--json", "--cycles", "200")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["ok"] is True and out["errors"] == []
    assert out["actuators"]["config_verified"] and out["bus_cycle"]["n"] == 200
    assert out["imu"]["rate_hz"] > 0 and "health" in out["imu"]
    arms = out["arms"]
    assert arms["ok"] and arms["start"]["ids"] == [11, 12, 13, 14, 15, 16] and arms["cycle"]["n"] == 200
    assert arms["incomplete_cycles"] <= 2 and arms["health"]["enabled"] is False  # torque left off


def test_selftest_can_backend(cli):
    r = cli("hw", "selftest", "--emulated", "--backend", "can", "--no-imu", "--json", "--cycles", "100")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["ok"] is True


def test_scan_and_ping_emulated(cli):
    r = cli("hw", "scan", "--emulated", "--json", "--max-id", "20")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert sorted(int(i) for i in out["found"]) == list(range(1, 11))
    assert [d["id"] for d in out["dynamixel"]] == [11, 12, 13, 14, 15, 16]  # the arms' servos
    assert all(d["model"] == 1030 and d["hardware_error"] == [] for d in out["dynamixel"])
    r = cli("hw", "ping", "--emulated", "--json")
    out = json.loads(r.stdout)
    assert r.returncode == 0 and out["ok"] and not out["missing"] and out["latency"]["n"] == 10
    assert out["dynamixel"]["ok"] and sorted(out["dynamixel"]["servos"]) == [str(i) for i in range(11, 17)]
    r = cli("hw", "scan", "--emulated", "--json", "--max-id", "3", "--no-arms")
    assert r.returncode == 0 and "dynamixel" not in json.loads(r.stdout)


def test_scan_reports_a_missing_dynamixel_port(cli):
    master, slave = os.openpty()  # a BEAR port where nothing answers
    try:
        r = cli("hw", "scan", "--json", "--port", os.ttyname(slave), "--dxl-port", "/dev/nonexistent-bruce-dxl",
                "--max-id", "1")
    finally:
        os.close(master)
        os.close(slave)
    out = json.loads(r.stdout)
    assert r.returncode == 1 and out["found"] == {}
    assert out["dynamixel"] == [] and "cannot open" in out["dynamixel_error"]


def test_calibrate_refuses_without_tty_and_runs_with_yes(cli):
    r = cli("hw", "calibrate", "--emulated")
    assert r.returncode == 2 and "--yes" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = cli("hw", "calibrate", "--emulated", "--yes", "--json", "--what", "bear")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["ok"] and out["bear"]["saved"] and len(out["bear"]["new"]) == 10


def test_bad_input_one_line_exit_2(cli):
    for args in (("hw", "scan", "--max-id", "999", "--emulated"), ("hw", "selftest", "--cycles", "0", "--emulated"),
                 ("hw", "ping", "--bogus")):
        r = cli(*args)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, (args, r.stderr)


def test_missing_port_is_reported(cli):
    r = cli("hw", "ping", "--port", "/dev/nonexistent-bruce-port")
    assert r.returncode == 2 and "cannot open serial port" in r.stderr


def test_emulate_with_rt_priority_answers_a_pybear_style_client(tmp_path):
    """``bruce hw emulate --rt-priority``: the emulated chain a vendor client is pointed at (behaviour only; its
    turnaround is benchmarked by ``bruce bench hw``, pybear_style)."""
    import subprocess
    import sys
    import time

    from bruce.bench.hw import PyBearStyleClient

    ports = tmp_path / "ports.json"
    proc = subprocess.Popen([sys.executable, "-m", "bruce.cli.main", "hw", "emulate", "--no-hil", "--duration", "20",
                             "--rt-priority", "10", "--ports-file", str(ports), "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        t_end = time.monotonic() + 60
        while not ports.exists() and time.monotonic() < t_end and proc.poll() is None:
            time.sleep(0.05)
        cl = PyBearStyleClient(json.loads(ports.read_text())["bear"], ping_timeout_s=0.5, bulk_timeout_s=0.5)
        assert cl.ping(1)[0] == 0x80
        ids = list(range(1, 11))
        res = cl.bulk(ids, cl.bulk_packet(ids, bytes((0x09, 0x08, 0x07))), 3)
        assert [r[0] for r in res] == ids
        cl.close()
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=30)
    assert json.loads(out)["bear_requests"] >= 2, err
    r = subprocess.run([sys.executable, "-m", "bruce.cli.main", "hw", "emulate", "--rt-priority", "0"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1
