"""``bruce shm``: every subcommand and every error path (exit 2, one line on stderr, nothing written)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from bruce.cli.main import main
from bruce.shm import Segment
from bruce.shm import schemas
from bruce.shm.names import shm_path
from tests.shm.test_helpers import DEMO_DTYPE, dead_writer, leftovers, ns  # noqa: F401 (fixture)


def run(capsys, *args: str) -> tuple[int, str, str]:
    """``bruce <args>`` in-process: (exit code, stdout, stderr)."""
    try:
        rc = main(list(args))
    except SystemExit as e:  # argparse errors
        rc = int(e.code or 0)
    out, err = capsys.readouterr()
    return rc, out, err


def assert_error(capsys, *args: str, match: str = "") -> str:
    rc, out, err = run(capsys, *args)
    assert rc == 2, (rc, out, err)
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "error" in lines[0], err
    assert match in lines[0], (match, lines[0])
    return lines[0]


def user_seq(ns: str) -> int:
    r = Segment.attach("user", schemas.USER, namespace=ns)
    try:
        return r.seq()
    finally:
        r.close()


def make_user(ns: str) -> None:
    """The stack's empty `user` segment, as the supervisor leaves it (created, released, nothing written)."""
    Segment.create("user", schemas.USER, namespace=ns, unlink_on_exit=False).close(unlink=False)


@pytest.fixture
def stack(ns):
    """A live "stack" in ``ns``: this process writes `sense`, and the `user` segment exists (`shm set` refuses a
    namespace without one)."""
    w = Segment.create("sense", schemas.SENSE, namespace=ns)
    make_user(ns)
    yield w
    w.close(unlink=True)


# ------------------------------------------------------------------------------------------- happy paths
def test_ls_show_set_watch_reset(capsys, ns):
    rc, out, _ = run(capsys, "shm", "ls", "--robot", ns)
    assert rc == 0 and "no segments" in out
    w = Segment.create("sense", schemas.SENSE, namespace=ns)
    w.write(schemas.SENSE.record(accel=[0.0, 0.0, 9.81], contacts=[1, 1, 0, 0]))
    make_user(ns)
    rc, out, _ = run(capsys, "shm", "set", "user", "vx=0.2", "mode=stand", "walk=1", "--robot", ns)
    assert rc == 0 and "vx=0.2" in out
    rc, out, _ = run(capsys, "shm", "ls", "--robot", ns, "--json", "--window", "0.05")
    assert rc == 0
    doc = json.loads(out)
    segs = {s["name"]: s for s in doc["segments"]}
    assert doc["namespace"] == ns and set(segs) == {"sense", "user"} and doc["backend"] == "c"
    assert segs["sense"]["state"] == "live" and segs["sense"]["writer_pid"] == os.getpid()
    assert segs["user"]["state"] == "closed" and segs["user"]["seq"] == 2 and segs["sense"]["rate_hz"] == 0.0
    rc, out, _ = run(capsys, "shm", "ls", "--robot", ns)
    assert rc == 0 and "sense" in out and "live" in out and "RATE_HZ" in out
    rc, out, _ = run(capsys, "shm", "show", "sense", "--robot", ns)
    assert rc == 0 and "[m/s^2]" in out and "9.81" in out
    rc, out, _ = run(capsys, "shm", "show", "user", "--robot", ns, "--json", "-f", "vx", "-f", "mode")
    doc = json.loads(out)
    assert doc["record"] == {"vx": 0.2, "mode": 1} and doc["writer_state"] == "closed"
    rc, out, _ = run(capsys, "shm", "show", "user", "--robot", ns, "-f", "mode")
    assert "stand (1)" in out
    # a second set keeps the other fields (read-modify-write) and records its source
    rc, out, _ = run(capsys, "shm", "set", "user", "vy=-0.1", "--robot", ns)
    rec = Segment.attach("user", schemas.USER, namespace=ns)
    r, seq, _ = rec.read()
    assert seq == 4 and float(r["vx"]) == 0.2 and float(r["vy"]) == -0.1 and int(r["walk"]) == 1
    assert int(r["source"]) == int(schemas.Source.CLI)
    rec.close()
    rc, out, _ = run(capsys, "shm", "watch", "sense", "--robot", ns, "--count", "2", "--hz", "50", "-f", "gyro")
    assert rc == 0 and out.count("gyro") == 2
    rc, out, _ = run(capsys, "shm", "watch", "sense", "--robot", ns, "--count", "2", "--hz", "50", "-f", "accel",
                     "--json")
    lines = [json.loads(x) for x in out.splitlines()]          # JSON Lines: one object per refresh
    assert rc == 0 and len(lines) == 2 and lines[0]["record"] == {"accel": [0.0, 0.0, 9.81]}
    assert lines[1]["segment"] == "sense" and lines[1]["writer_state"] == "live"
    rc, out, _ = run(capsys, "shm", "reset", "--robot", ns, "--json")
    assert rc == 0 and json.loads(out)["removed"] == [{"name": "user", "state": "closed"}]
    assert leftovers(ns) == [f"bruce.{ns}.sense"]
    w.close(unlink=True)
    rc, out, _ = run(capsys, "shm", "reset", "--robot", ns)
    assert rc == 0 and "nothing to remove" in out


def test_show_any_dtype_and_stale_state(capsys, ns):
    dead_writer(ns, "demo", n_writes=2)
    rc, out, _ = run(capsys, "shm", "show", "demo", "--robot", ns, "--json")
    doc = json.loads(out)
    assert rc == 0 and doc["writer_state"] == "stale" and doc["record"]["counter"] == 2
    rc, out, _ = run(capsys, "shm", "ls", "--robot", ns)
    assert "stale" in out
    rc, out, _ = run(capsys, "shm", "reset", "--robot", ns)
    assert rc == 0 and "removed" in out and leftovers(ns) == []


def test_reset_all_refuses_live_writers_unless_forced(capsys, ns):
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    assert_error(capsys, "shm", "reset", "--all", "--robot", ns, match="live writers")
    assert leftovers(ns) == [f"bruce.{ns}.demo"]
    rc, out, _ = run(capsys, "shm", "reset", "--all", "--force", "--robot", ns)
    assert rc == 0 and leftovers(ns) == []
    w.close(unlink=True)


def _as_from_a_terminal() -> None:
    """The child gets SIGINT as a shell gives it: default disposition, not blocked. The test process's own state
    must not leak into it (a library of an earlier test in this process can leave SIGINT ignored or blocked in the
    main thread, both inherited across exec: the Ctrl-C under test was then never delivered)."""
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_watch_exits_cleanly_on_ctrl_c(ns):
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    w.write({"counter": 1})
    p = subprocess.Popen([sys.executable, "-m", "bruce.cli.main", "shm", "watch", "demo", "--robot", ns,
                          "--hz", "20"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         preexec_fn=_as_from_a_terminal)
    try:
        assert "counter" in p.stdout.readline() + p.stdout.readline()
        time.sleep(0.2)
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=30)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 0 and "Traceback" not in err
    w.close(unlink=True)


# ------------------------------------------------------------------------------------------- error paths
BAD_ROBOT = ["a.b", "", "x/y"]


@pytest.mark.parametrize("sub", [["ls"], ["show", "user"], ["watch", "user"], ["set", "user", "vx=0"],
                                 ["reset"]])
@pytest.mark.parametrize("robot", BAD_ROBOT)
def test_bad_robot_name(capsys, sub, robot):
    assert_error(capsys, "shm", *sub, "--robot", robot, match="namespace")


@pytest.mark.parametrize("args,match", [
    (["shm"], ""),
    (["shm", "nope"], "invalid choice"),
    (["shm", "ls", "--window", "0"], "must be > 0"),
    (["shm", "ls", "--window", "nan"], "finite"),
    (["shm", "show"], "required"),
    (["shm", "watch", "demo", "--hz", "0"], "must be > 0"),
    (["shm", "watch", "demo", "--hz", "inf"], "finite"),
    (["shm", "watch", "demo", "--count", "-1"], ">= 0"),
    (["shm", "watch", "demo", "--count", "x"], "integer"),
    (["shm", "set", "user"], "required"),
    (["shm", "reset", "--force"], "--force only applies with --all"),
])
def test_argument_errors(capsys, ns, args, match):
    rc, out, err = run(capsys, *args, *(["--robot", ns] if len(args) > 1 else []))
    assert rc == 2
    if args == ["shm"]:
        assert "usage" in err  # a group without its subcommand prints its help, exit 2
        return
    lines = err.strip().splitlines()
    assert len(lines) == 1 and match in lines[0], err


def test_missing_and_corrupt_segments(capsys, ns):
    for sub in (["show", "demo"], ["watch", "demo", "--count", "1"]):
        assert_error(capsys, "shm", *sub, "--robot", ns, match="no segment")
    with open(shm_path(ns, "junk"), "wb") as f:
        f.write(b"x" * 400)
    os.chmod(shm_path(ns, "junk"), 0o600)  # as the stack's own files (a mode open to others is refused first)
    assert_error(capsys, "shm", "show", "junk", "--robot", ns, match="not an initialised bruce segment")
    with open(shm_path(ns, "tiny"), "wb") as f:
        f.write(b"x" * 10)
    os.chmod(shm_path(ns, "tiny"), 0o600)
    assert_error(capsys, "shm", "show", "tiny", "--robot", ns, match="not a bruce segment")
    rc, out, _ = run(capsys, "shm", "ls", "--robot", ns)
    assert rc == 0 and "corrupt" in out


def test_unknown_field_in_show_and_watch(capsys, ns):
    with Segment.create("demo", DEMO_DTYPE, namespace=ns):
        for sub in ("show", "watch"):
            assert_error(capsys, "shm", sub, "demo", "-f", "nope", "--robot", ns, match="no field 'nope'")


@pytest.mark.parametrize("assign,match", [
    (["vx=nan"], "finite"),
    (["vx=inf"], "finite"),
    (["vx=-inf"], "finite"),
    (["vx=0.9"], "out of range"),
    (["yaw_rate=-9"], "out of range"),
    (["vx=fast"], "expected a number"),
    (["walk=0.5"], "integer"),
    (["walk=2"], "out of range"),
    (["mode=run"], "not one of"),
    (["mode=7"], "not one of"),
    (["mode=1.5"], "not one of"),
    (["nope=1"], "no field 'nope'"),
    (["t_ns=5"], "not operator-settable"),
    (["source=cli"], "not operator-settable"),
    (["vx"], "expected FIELD=VALUE"),
    (["vx="], "expected FIELD=VALUE"),
    (["=1"], "expected FIELD=VALUE"),
    (["vx=0.1", "vx=0.2"], "given twice"),
    (["vx=0.1", "vy=9"], "out of range"),  # one bad value: nothing written, not even vx
])
def test_set_rejects_bad_values_and_writes_nothing(capsys, ns, stack, assign, match):
    rc, _, _ = run(capsys, "shm", "set", "user", "vx=0.05", "--robot", ns)
    assert rc == 0 and user_seq(ns) == 2
    assert_error(capsys, "shm", "set", "user", *assign, "--robot", ns, match=match)
    r = Segment.attach("user", schemas.USER, namespace=ns)
    rec, seq, _ = r.read()
    r.close()
    assert seq == 2 and float(rec["vx"]) == 0.05


def test_set_refuses_segments_that_are_not_operator_writable(capsys, ns):
    assert_error(capsys, "shm", "set", "sense", "accel=1", "--robot", ns, match="not operator-writable")
    assert_error(capsys, "shm", "set", "nosuch", "x=1", "--robot", ns, match="no schema for segment")
    assert leftovers(ns) == []


def test_set_refuses_while_a_live_writer_owns_the_segment(capsys, ns, stack):
    w = Segment.create("user", schemas.USER, namespace=ns)
    w.write(schemas.USER.record(vx=0.1))
    assert_error(capsys, "shm", "set", "user", "vx=0.2", "--robot", ns, match="already written by live pid")
    assert user_seq(ns) == 2
    w.close(unlink=True)


def test_set_refuses_a_user_segment_of_another_schema(capsys, ns, stack):
    w = Segment.create("user", DEMO_DTYPE, namespace=ns)
    assert_error(capsys, "shm", "set", "user", "vx=0.2", "--robot", ns, match="holds schema")
    w.close(unlink=True)


def test_default_robot_namespace_comes_from_config(capsys, robot):
    from bruce.shm.names import default_namespace

    assert default_namespace() == robot.name
    rc, out, _ = run(capsys, "shm", "ls", "--json", "--window", "0.01")
    assert rc == 0 and json.loads(out)["namespace"] == robot.name


def test_extension_hook_registers_subcommands(capsys):
    """Every bruce.cli.shm_<name> module with register_shm(subparsers, parent) adds its subcommand: `shm record`
    comes from bruce.cli.shm_record, and `bruce shm --help` lists it."""
    import bruce.cli.shm as cli_shm
    import bruce.cli.shm_record as shm_record

    assert shm_record in cli_shm._extensions()
    rc, out, _ = run(capsys, "shm", "record", "--help")
    assert rc == 0 and "MCAP" in out


# ------------------------------------------------------------------------------------------- issue 19: corrupt
@pytest.mark.parametrize("damage", ["json", "truncated", "magic_only"])
def test_ls_show_reset_on_a_corrupt_segment(capsys, ns, damage):
    """A corrupt header used to crash ls/show/reset with a JSONDecodeError traceback."""
    from bruce.shm import layout as L

    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    w.write({"counter": 1})
    w.close(unlink=False)
    path = shm_path(ns, "demo")
    with open(path, "r+b") as f:
        if damage == "json":
            f.seek(L.HEADER_SIZE)
            f.write(b"{not json at all")
        elif damage == "truncated":
            f.truncate(100)
        else:
            f.truncate(L.HEADER_SIZE)
            f.seek(0)
            f.write(L.MAGIC)
    rc, out, err = run(capsys, "shm", "ls", "--robot", ns, "--window", "0.01")
    assert rc == 0 and "corrupt" in out and "Traceback" not in err, (out, err)
    assert_error(capsys, "shm", "show", "demo", "--robot", ns, match="demo")
    rc, out, err = run(capsys, "shm", "reset", "--robot", ns)
    assert rc == 0 and "removed" in out and leftovers(ns) == [], (out, err)


def test_reset_never_removes_another_users_file(capsys, ns):
    if os.geteuid() != 0:
        pytest.skip("chown to another uid needs root")
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    w.close(unlink=False)
    os.chown(shm_path(ns, "demo"), 65534, 65534)
    rc, out, err = run(capsys, "shm", "ls", "--robot", ns, "--window", "0.01")
    assert rc == 0 and "foreign" in out and "uid 65534" in out, out
    rc, out, err = run(capsys, "shm", "reset", "--robot", ns, "--all")
    assert rc == 0 and leftovers(ns) == [f"bruce.{ns}.demo"], (out, err)


# ------------------------------------------------------------------------------------------- issue 19: e-stop
def test_set_to_a_namespace_without_a_live_stack_is_refused_and_leaves_nothing(capsys, ns):
    """Attack: `bruce shm set user estop=1 --robot TYPO` printed `seq 2: estop=1`, exited 0 and left a segment."""
    valid = {"user": "estop=1", "arms_command": "active=1"}   # a valid assignment per operator-writable segment
    for seg in [s.name for s in schemas.SCHEMAS.values() if s.operator_writable]:
        assert_error(capsys, "shm", "set", seg, valid[seg], "--robot", ns, match="no running stack")
    assert_error(capsys, "shm", "estop", "--robot", ns, match="no running stack")
    assert_error(capsys, "shm", "estop", "--reset", "--robot", ns, match="no running stack")
    assert leftovers(ns) == []
    dead_writer(ns, "demo")  # only a dead writer's leftovers: still no stack
    assert_error(capsys, "shm", "set", "user", "estop=1", "--robot", ns, match="no running stack")
    assert leftovers(ns) == [f"bruce.{ns}.demo"]


def test_set_never_carries_an_invalid_field_forward(capsys, ns, stack):
    """Attack: a NaN pitch written into `user` through the API survived later validated `shm set` calls."""
    import numpy as np

    w = Segment.create("user", schemas.USER, namespace=ns, unlink_on_exit=False)
    rec = schemas.USER.record(mode=1, vx=0.1)
    rec["pitch"] = np.nan
    w.write(rec)
    w.close(unlink=False)
    rc, out, err = run(capsys, "shm", "set", "user", "vy=0.1", "--robot", ns)
    assert rc == 0 and "pitch" in err, (out, err)
    r = Segment.attach("user", schemas.USER, namespace=ns)
    rec, _, _ = r.read()
    r.close()
    assert float(rec["pitch"]) == 0.0 and float(rec["vx"]) == 0.1 and float(rec["vy"]) == 0.1
    assert schemas.check_record(schemas.USER, rec) == ""


def test_estop_latches_while_another_tool_holds_user_until_reset(capsys, ns, stack):
    """Attack: while teleop held the `user` writer nobody else could e-stop."""
    from bruce.shm.estop import EstopMonitor

    teleop = Segment.create("user", schemas.USER, namespace=ns)  # the user writer is held
    mon = EstopMonitor(ns)
    assert not mon.active()
    assert_error(capsys, "shm", "set", "user", "estop=1", "--robot", ns, match="bruce shm estop")
    rc, out, err = run(capsys, "shm", "estop", "--robot", ns, "--reason", "test")
    assert rc == 0 and "LATCHED" in out, (out, err)
    mon._next_try = 0  # the monitor found no latch before: look again now (it does so every 0.1 s)
    assert mon.active() and mon.reason == "test"
    for _ in range(3):
        assert mon.active()  # latched: stays on
    rc, out, _ = run(capsys, "shm", "estop", "--status", "--robot", ns, "--json")
    assert rc == 0 and json.loads(out)["latched"] is True
    rc, out, _ = run(capsys, "shm", "estop", "--reset", "--robot", ns)
    assert rc == 0 and "released" in out and not mon.active()
    mon.close()
    teleop.close(unlink=True)


def test_ls_shows_bringup_mode_and_a_latched_estop(capsys, ns, stack):
    from bruce.shm import estop

    hw = Segment.create("hw_health", schemas.HW_HEALTH, namespace=ns)
    hw.write(schemas.HW_HEALTH.record(bringup=1, torque_scale=0.2))
    estop.trigger(ns, "operator", schemas.Source.CLI)
    rc, out, _ = run(capsys, "shm", "ls", "--robot", ns, "--window", "0.01")
    assert rc == 0 and "BRING-UP MODE: torque limits x0.20" in out and "E-STOP LATCHED (operator)" in out
    rc, out, _ = run(capsys, "shm", "ls", "--robot", ns, "--window", "0.01", "--json")
    doc = json.loads(out)
    assert doc["hardware"]["bringup"] is True and doc["estop"]["latched"] is True
    hw.close(unlink=True)
