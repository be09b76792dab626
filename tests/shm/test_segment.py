"""Segment API: round trip, schema mismatch, dead writers, reclaiming, permissions, namespaces, waits, cleanup."""

from __future__ import annotations

import os
import stat
import struct
import sys
import threading
import time

import numpy as np
import pytest

from bruce.shm import SchemaMismatch, Segment, SegmentNotFound, StaleWriter, WriterExists
from bruce.shm import layout as L
from bruce.shm import schemas
from bruce.shm.admin import reset, scan
from bruce.shm.backend import backend_name
from bruce.shm.names import list_segments, shm_path
from bruce.shm.proc import is_alive, self_identity
from tests.shm.test_helpers import (DEMO_DTYPE, DEMO_DTYPE_CODE, dead_writer, leftovers, ns,  # noqa: F401 (fixture)
                              run_child)


@pytest.fixture(params=["c", "python"])
def backend(request, monkeypatch):
    """Run a test with the compiled helper and with the pure-Python fallback."""
    monkeypatch.setenv("BRUCE_SHM_BACKEND", request.param)
    assert backend_name() == request.param
    return request.param


def demo(k: int) -> np.ndarray:
    rec = np.zeros((), DEMO_DTYPE)
    rec["counter"] = k
    rec["x"] = [k, 2 * k, 3 * k, 4 * k]
    return rec


def test_round_trip_sequence_and_time_stamps(ns, backend):
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
    rec, seq, t = r.read()
    assert (seq, t, int(rec["counter"])) == (0, 0, 0)  # nothing written yet
    t0 = time.monotonic_ns()
    assert w.write(demo(1)) == 2
    rec, seq, t = r.read()
    assert seq == 2 and int(rec["counter"]) == 1 and list(rec["x"]) == [1, 2, 3, 4]
    assert t0 <= t <= time.monotonic_ns()  # default stamp: monotonic time of the write
    assert w.write(demo(2), t_ns=123_456) == 4  # a lockstep simulator stamps simulated time
    rec2, seq2, t2 = r.read()
    assert (seq2, t2, int(rec2["counter"])) == (4, 123_456, 2)
    assert int(rec["counter"]) == 1  # the first copy is a copy, not a live view
    assert r.seq() == w.seq() == 4
    out = np.empty((), DEMO_DTYPE)
    assert r.read_into(out) == (4, 123_456) and int(out["counter"]) == 2
    w.write({"counter": 3})
    assert int(r.read()[0]["counter"]) == 3
    r.close()
    w.close(unlink=True)
    assert leftovers(ns) == []


def test_heartbeat_without_a_record(ns):
    with Segment.create("demo", DEMO_DTYPE, namespace=ns) as w:
        w.write(demo(1))
        hb0 = w.heartbeat_ns()
        w.heartbeat()
        assert w.heartbeat_ns() > hb0 and w.seq() == 2
        assert 0 <= w.status().heartbeat_age_ms() < w.status().age_ms()
        assert w.last_write_ns() <= hb0


def test_write_rejects_foreign_records(ns):
    with Segment.create("demo", DEMO_DTYPE, namespace=ns) as w:
        with pytest.raises(SchemaMismatch):
            w.write(np.zeros((), np.dtype([("counter", "i8"), ("y", "f8", (4,))])))
        with pytest.raises(Exception, match="unknown field"):
            w.write({"nope": 1})
        assert w.seq() == 0


def test_schema_mismatch_names_both_schemas(ns):
    with Segment.create("sense", schemas.SENSE, namespace=ns):
        with pytest.raises(SchemaMismatch) as e:
            Segment.attach("sense", schemas.JOINTS, namespace=ns)
        msg = str(e.value)
        assert "'sense' v1" in msg and "'joints' v1" in msg
        with pytest.raises(SchemaMismatch):
            Segment.attach("sense", DEMO_DTYPE, namespace=ns)
        # the same dtype under another schema version is a mismatch too
        v2 = schemas.Schema("sense", 2, "driver", "", schemas.SENSE.fields)
        with pytest.raises(SchemaMismatch, match="v2"):
            Segment.attach("sense", v2, namespace=ns)
        # a reader that does not know the schema gets the stored one
        r = Segment.attach("sense", None, namespace=ns)
        assert r.dtype == schemas.SENSE.dtype and r.schema_name == "sense"
        r.close()


def test_missing_segment_and_attach_timeout(ns):
    with pytest.raises(SegmentNotFound, match=f"/bruce.{ns}.demo"):
        Segment.attach("demo", DEMO_DTYPE, namespace=ns)
    timer = threading.Timer(0.05, lambda: holder.append(Segment.create("demo", DEMO_DTYPE, namespace=ns)))
    holder: list[Segment] = []
    timer.start()
    r = Segment.attach("demo", DEMO_DTYPE, namespace=ns, timeout=10.0)
    timer.join()
    r.close()
    holder[0].close(unlink=True)


def test_one_live_writer_only(ns):
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    with pytest.raises(WriterExists, match=str(os.getpid())):
        Segment.create("demo", DEMO_DTYPE, namespace=ns)
    p = run_child(f"""
from bruce.shm import Segment, WriterExists
import numpy as np
try:
    Segment.create("demo", {DEMO_DTYPE_CODE}, namespace={ns!r})
except WriterExists as e:
    print("refused:", e)
""")
    assert "refused:" in p.stdout, p.stderr
    w.close(unlink=True)


def test_dead_writer_is_stale_then_reclaimed_in_place(ns, backend):
    pid = dead_writer(ns, "demo", n_writes=3)
    r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)  # attaching to a stale segment works ...
    assert r.stale and not r.writer_alive() and r.writer_pid == pid  # ... and reports it
    st = r.status()
    assert st.writer_state == "stale" and st.seq == 6 and st.write_count == 3
    rec, seq, _ = r.read()
    assert int(rec["counter"]) == 3 and seq == 6  # the last record stays readable; the reader judges its age
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)  # a fresh writer reclaims it in place
    assert w.writer_pid == os.getpid() and not r.stale and r.writer_alive()
    assert w.write(demo(4)) == 8  # the sequence continues
    rec, seq, _ = r.wait_newer(6, timeout=5.0)  # the reader attached before the restart keeps working
    assert int(rec["counter"]) == 4 and seq == 8 and not r.is_orphaned()
    r.close()
    w.close(unlink=True)
    assert leftovers(ns) == []


def test_stale_segment_of_another_schema_is_replaced(ns):
    dead_writer(ns, "demo")
    old = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
    w = Segment.create("demo", schemas.SENSE, namespace=ns)
    assert old.is_orphaned() and w.seq() == 0
    with pytest.raises(SchemaMismatch):
        Segment.attach("demo", DEMO_DTYPE, namespace=ns)
    old.close()
    w.close(unlink=True)


def test_writer_killed_mid_write(ns, backend):
    dead_writer(ns, "demo", n_writes=2, mid_write=True)
    r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
    with pytest.raises(StaleWriter, match="died during a write"):
        r.read()
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    w.write(demo(9))  # the first write of the new writer completes the odd sequence
    rec, seq, _ = r.read()
    assert seq % 2 == 0 and int(rec["counter"]) == 9
    r.close()
    w.close(unlink=True)


def test_pid_reuse_is_not_alive():
    pid, start = self_identity()
    assert is_alive(pid, start)
    assert not is_alive(pid, start + 1)  # same pid, another process start time: a reused pid
    assert not is_alive(0, 0)


def test_owner_only_permissions_even_with_a_permissive_umask(ns):
    old = os.umask(0)
    try:
        w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    finally:
        os.umask(old)
    assert stat.S_IMODE(os.stat(shm_path(ns, "demo")).st_mode) == 0o600
    w.close(unlink=True)


def test_namespaces_do_not_collide(ns):
    other = ns + "b"
    try:
        a = Segment.create("demo", DEMO_DTYPE, namespace=ns)
        b = Segment.create("demo", DEMO_DTYPE, namespace=other)  # same name, other robot: no WriterExists
        a.write(demo(1))
        b.write(demo(2))
        b.write(demo(3))
        ra = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
        rb = Segment.attach("demo", DEMO_DTYPE, namespace=other)
        assert int(ra.read()[0]["counter"]) == 1 and int(rb.read()[0]["counter"]) == 3
        assert list_segments(ns) == ["demo"] and list_segments(other) == ["demo"]
        for s in (ra, rb):
            s.close()
        a.close(unlink=True)
        b.close(unlink=True)
    finally:
        from tests.shm.test_helpers import remove_all

        remove_all(other)


def test_wait_newer_times_out_without_burning_cpu(ns, backend):
    with Segment.create("demo", DEMO_DTYPE, namespace=ns) as w:
        r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
        w.write(demo(1))
        assert r.wait_newer(0, timeout=0.1)[1] == 2  # already newer: returns at once
        t0, c0 = time.monotonic(), time.process_time()
        with pytest.raises(TimeoutError, match="newer than seq 2"):
            r.wait_newer(2, timeout=0.3)
        waited, cpu = time.monotonic() - t0, time.process_time() - c0
        assert waited >= 0.29  # it really waited ...
        assert cpu < 0.1  # ... blocked in the kernel, not polling
        assert r.status().waiters == 0
        r.close()


def test_wait_newer_wakes_on_write_from_a_thread(ns, backend):
    with Segment.create("demo", DEMO_DTYPE, namespace=ns) as w:
        r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
        t = threading.Timer(0.05, lambda: w.write(demo(5)))
        t.start()
        rec, seq, _ = r.wait_newer(0, timeout=10.0)
        t.join()
        assert int(rec["counter"]) == 5 and seq == 2
        r.close()


def test_every_waiting_reader_process_wakes(ns):
    """Three reader processes block in wait_newer on one segment; one write must wake all of them."""
    import subprocess
    import sys

    n = 3
    with Segment.create("demo", DEMO_DTYPE, namespace=ns) as w:
        code = f"""
import numpy as np
from bruce.shm import Segment
r = Segment.attach("demo", {DEMO_DTYPE_CODE}, namespace={ns!r})
print("ready", flush=True)
rec, seq, t = r.wait_newer(0, timeout=30.0)
print("woke", int(rec["counter"]), seq, flush=True)
"""
        procs = [subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  text=True) for _ in range(n)]
        for p in procs:
            assert p.stdout.readline().strip() == "ready"
        deadline = time.monotonic() + 20
        while w.status().waiters < n and time.monotonic() < deadline:  # all blocked in the futex
            time.sleep(0.01)
        assert w.status().waiters == n
        w.write(demo(7))
        outs = [p.communicate(timeout=30) for p in procs]
    for (out, err), p in zip(outs, procs):
        assert p.returncode == 0, err
        assert out.strip() == "woke 7 2"


def test_c_writer_python_reader_interoperate(ns, monkeypatch):
    monkeypatch.setenv("BRUCE_SHM_BACKEND", "c")
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    monkeypatch.setenv("BRUCE_SHM_BACKEND", "python")
    r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
    w.write(demo(3))
    assert int(r.read()[0]["counter"]) == 3
    r.close()
    w.close(unlink=True)


def test_close_states_and_orphans(ns):
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
    w.write(demo(1))
    w.close(unlink=False)  # closed cleanly, segment kept (state "closed", not stale)
    assert leftovers(ns) == [f"bruce.{ns}.demo"]
    st = r.status()
    assert st.writer_state == "closed" and st.writer_pid == 0 and not r.stale
    with pytest.raises(ValueError):
        w.write(demo(2))
    w2 = Segment.create("demo", DEMO_DTYPE, namespace=ns)  # reclaim a closed segment
    w2.close(unlink=True)
    assert leftovers(ns) == [] and r.is_orphaned()
    r.close()


def test_attaching_process_exit_leaves_the_segment(ns):
    """No resource tracker: a reader process that exits must not unlink or warn about the segment."""
    with Segment.create("demo", DEMO_DTYPE, namespace=ns) as w:
        w.write(demo(1))
        p = run_child(f"""
from bruce.shm import Segment
r = Segment.attach("demo", None, namespace={ns!r})
print(int(r.read()[0]["counter"]))
""")
        assert p.returncode == 0 and p.stdout.strip() == "1" and p.stderr == ""
        assert leftovers(ns) == [f"bruce.{ns}.demo"]
    assert leftovers(ns) == []


def test_writer_unlinks_at_garbage_collection(ns):
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    del w
    import gc

    gc.collect()
    assert leftovers(ns) == []
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns, unlink_on_exit=False)
    del w
    gc.collect()
    assert leftovers(ns) == [f"bruce.{ns}.demo"]


def test_scan_and_reset(ns):
    dead_writer(ns, "stale")
    live = Segment.create("live", DEMO_DTYPE, namespace=ns)
    closed = Segment.create("closed", DEMO_DTYPE, namespace=ns)
    closed.close(unlink=False)
    with open(shm_path(ns, "junk"), "wb") as f:
        f.write(b"\0" * 300)
    os.chmod(shm_path(ns, "junk"), 0o600)  # the stack's own mode (one open to others is "foreign")
    states = {e.name: e.state for e in scan(ns)}
    assert states == {"stale": "stale", "live": "live", "closed": "closed", "junk": "corrupt"}
    removed = {e.name for e in reset(ns)}
    assert removed == {"stale", "closed", "junk"} and list_segments(ns) == ["live"]
    with pytest.raises(Exception, match="live writers: live"):
        reset(ns, everything=True)
    assert list_segments(ns) == ["live"]
    assert {e.name for e in reset(ns, everything=True, force=True)} == {"live"}
    assert list_segments(ns) == []
    live.close(unlink=True)  # its name is gone already: nothing to unlink, no error


def test_layout_offsets_agree_with_the_c_helper():
    from bruce.shm import _seqlock

    for name in ("OFF_SEQ", "OFF_FUTEX", "OFF_T_STAMP", "OFF_T_MONO", "OFF_WRITE_COUNT", "OFF_HEARTBEAT",
                 "OFF_WAITERS"):
        assert getattr(_seqlock, name) == getattr(L, name)


def test_header_is_self_describing(ns):
    with Segment.create("state", schemas.STATE, namespace=ns) as w:
        hdr = L.HeaderInfo(w._mv)
        assert hdr.magic_ok and hdr.dtype() == schemas.STATE.dtype and hdr.schema_name == "state"
        assert hdr.payload_off % 64 == 0 and hdr.payload_size == schemas.STATE.dtype.itemsize
        assert struct.unpack_from("<i", w._mv, L.OFF_PID)[0] == os.getpid()


def test_backend_choice(monkeypatch):
    import platform

    from bruce.shm import backend

    monkeypatch.setenv("BRUCE_SHM_BACKEND", "python")
    monkeypatch.setattr(platform, "machine", lambda: "aarch64")
    with pytest.raises(RuntimeError, match="weak memory model"):  # no barriers in the fallback: refused on ARM
        backend.seqlock_class()
    monkeypatch.setenv("BRUCE_SHM_ALLOW_UNSAFE", "1")
    assert backend.seqlock_class().__module__ == "bruce.shm._pyseqlock"
    monkeypatch.setenv("BRUCE_SHM_BACKEND", "")
    assert backend.seqlock_class().__module__ == "bruce.shm._seqlock"  # the compiled helper works on any CPU


def test_create_without_dtype_uses_the_registered_schema(ns):
    with Segment.create("command_joints", namespace=ns) as w:
        assert w.dtype == schemas.COMMAND_JOINTS.dtype and w.schema_name == "command_joints"
        r = Segment.attach("command_joints", schemas.COMMAND_JOINTS, namespace=ns)
        rec, seq, _ = r.read()
        assert seq == 0 and int(rec["mode"]) == schemas.CommandMode.DAMPING and int(rec["tick"]) == -1
        r.close()
    with Segment.create("state", namespace=ns):  # before the first write, readers see the schema's defaults
        r = Segment.attach("state", namespace=ns)
        assert np.array_equal(r.read()[0]["R_wb"], np.eye(3))
        r.close()


def test_closing_while_another_thread_waits(ns, backend):
    """close() makes a thread blocked in wait_newer leave (ValueError) before unmapping: no use after unmap."""
    with Segment.create("demo", DEMO_DTYPE, namespace=ns):
        r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
        errors: list[BaseException] = []

        def waiter() -> None:
            try:
                r.wait_newer(0, timeout=30.0)
            except BaseException as e:  # noqa: BLE001 (reported below)
                errors.append(e)

        t = threading.Thread(target=waiter)
        t.start()
        deadline = time.monotonic() + 10
        while r.status().waiters == 0 and time.monotonic() < deadline:
            time.sleep(0.005)
        r.close()
        t.join(10)
        assert not t.is_alive()                    # woken by close, not by its 30 s wait timeout (join gives 10 s)
        assert len(errors) == 1 and isinstance(errors[0], ValueError) and "closed" in str(errors[0])


def test_concurrent_creators_give_exactly_one_writer(ns):
    """Several processes create the same segment at once (fresh, then over a stale one of another schema)."""
    import subprocess
    import sys

    code = f"""
import sys
from bruce.shm import Segment, WriterExists
from bruce.shm import schemas
print("ready", flush=True)
sys.stdin.readline()
try:
    w = Segment.create("demo", schemas.SENSE, namespace={ns!r})
    print("writer", flush=True)
    sys.stdin.readline()  # hold the segment until every process has reported
    w.close(unlink=False)
except WriterExists:
    print("refused", flush=True)
    sys.stdin.readline()
"""
    for round_ in range(2):
        if round_ == 1:
            dead_writer(ns, "demo")  # now a stale segment of another schema must be replaced exactly once
        procs = [subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True) for _ in range(4)]
        try:
            for p in procs:
                assert p.stdout.readline().strip() == "ready", p.stderr.read()
            for p in procs:  # release them together
                p.stdin.write("go\n")
                p.stdin.flush()
            results = sorted(p.stdout.readline().strip() for p in procs)
            for p in procs:
                p.stdin.write("done\n")
                p.stdin.flush()
            errs = [p.communicate(timeout=60)[1] for p in procs]
        finally:
            for p in procs:
                if p.poll() is None:
                    p.kill()
        assert results == ["refused", "refused", "refused", "writer"], (results, errs)
        r = Segment.attach("demo", schemas.SENSE, namespace=ns)
        assert r.status().writer_state == "closed"
        r.close()


def test_forked_child_is_not_a_writer(ns):
    """A child forked from a writer neither keeps the writer's lock nor writes nor unlinks at its exit."""
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    w.write(demo(1))
    go_r, go_w = os.pipe()
    ready_r, ready_w = os.pipe()
    pid = os.fork()
    if pid == 0:  # child (the fork hook has already run when os.fork returns here)
        code = 0
        try:
            os.close(go_w)
            os.write(ready_w, b"r")
            try:
                w.write(demo(2))
                code = 3
            except Exception as e:  # noqa: BLE001
                code = 0 if "not the writer" in str(e) else 4
            if code == 0 and int(w.read()[0]["counter"]) != 1:
                code = 5
            os.read(go_r, 1)  # stay alive while the parent hands the segment to a new writer
            w.close(unlink=True)  # a child's close must not clear the pid or unlink
        finally:
            os._exit(code)
    os.close(go_r)
    try:
        assert os.read(ready_r, 1) == b"r"  # until then the child may not have dropped its copy of the lock
        w.close(unlink=False)
        w2 = Segment.create("demo", DEMO_DTYPE, namespace=ns)  # the live child does not hold the lock
        os.write(go_w, b"x")
    finally:
        for fd in (go_w, ready_r, ready_w):
            os.close(fd)
        _, status = os.waitpid(pid, 0)
    assert os.WEXITSTATUS(status) == 0
    assert leftovers(ns) == [f"bruce.{ns}.demo"] and w2.writer_pid == os.getpid() and w2.seq() == 2
    w2.close(unlink=True)


def test_reader_cannot_write(ns):
    with Segment.create("demo", DEMO_DTYPE, namespace=ns):
        r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
        with pytest.raises(Exception, match="not the writer"):
            r.write(demo(1))
        r.close()


# ------------------------------------------------------------------------------------------- issue 19: attacks
OTHER_UID = 65534  # nobody


def as_other_user(fn) -> int:
    """Run ``fn()`` in a forked child that dropped to uid/gid 65534; return its exit status (fn's int, or 99 on
    an exception; the child's stderr shows it). Skips unless this test runs as root (CI does)."""
    if os.geteuid() != 0:
        pytest.skip("dropping to another uid needs root (CI runs the tests as root)")
    pid = os.fork()
    if pid == 0:  # child: never return into pytest
        code = 99
        try:
            os.setgroups([])
            os.setgid(OTHER_UID)
            os.setuid(OTHER_UID)
            code = int(fn() or 0)
        except BaseException as e:  # noqa: BLE001 - reported through the exit status
            print(f"child: {type(e).__name__}: {e}", file=sys.stderr, flush=True)
        os._exit(code)
    _, status = os.waitpid(pid, 0)
    return os.waitstatus_to_exitcode(status)


def test_segment_of_another_user_is_refused_at_start(ns):
    """Attack: another user creates the stack's segment beforehand (valid header, mode 0666) and keeps it mapped
    to write torque commands into it. The stack must refuse the name with one line naming file and owner."""
    import fcntl as _f  # noqa: F401

    r_fd, w_fd = os.pipe()

    def squat() -> int:
        w = Segment.create("demo", DEMO_DTYPE, namespace=ns, unlink_on_exit=False)
        os.chmod(shm_path(ns, "demo"), 0o666)
        w.close(unlink=False)
        os.write(w_fd, b"x")
        return 0

    assert as_other_user(squat) == 0 and os.read(r_fd, 1) == b"x"
    st = os.stat(shm_path(ns, "demo"))
    assert st.st_uid == OTHER_UID
    from bruce.shm.errors import ForeignSegment

    for opener in (lambda: Segment.create("demo", DEMO_DTYPE, namespace=ns),
                   lambda: Segment.attach("demo", DEMO_DTYPE, namespace=ns)):
        with pytest.raises(ForeignSegment) as e:
            opener()
        msg = str(e.value)
        assert shm_path(ns, "demo") in msg and f"uid {OTHER_UID}" in msg and "\n" not in msg
    assert os.stat(shm_path(ns, "demo")).st_uid == OTHER_UID  # untouched: nothing written into it
    os.close(r_fd)
    os.close(w_fd)


def test_another_user_cannot_open_truncate_or_take_over_a_stack_segment(ns):
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    w.write(demo(5))
    path = shm_path(ns, "demo")

    def attack() -> int:
        import posix_ipc

        from bruce.shm import ShmError

        fails = 0
        for mode in (os.O_RDONLY, os.O_RDWR):
            try:
                os.open(path, mode)
            except PermissionError:
                fails += 1
        try:
            os.truncate(path, 0)
        except PermissionError:
            fails += 1
        try:
            os.unlink(path)  # /dev/shm is sticky: only the owner (or root) removes a name
        except PermissionError:
            fails += 1
        try:
            posix_ipc.SharedMemory(shm_name_of(ns), 0)
        except posix_ipc.PermissionsError:
            fails += 1
        for opener in (lambda: Segment.attach("demo", DEMO_DTYPE, namespace=ns),
                       lambda: Segment.create("demo", DEMO_DTYPE, namespace=ns)):
            try:
                opener()
            except ShmError as e:  # one line naming the owner, never a traceback
                fails += "uid 0" in str(e)
        return fails

    assert as_other_user(attack) == 7
    rec, seq, _ = w.read() if False else Segment.attach("demo", DEMO_DTYPE, namespace=ns).read()
    assert int(rec["counter"]) == 5 and seq == 2
    w.close(unlink=True)


def shm_name_of(ns: str) -> str:
    return f"/bruce.{ns}.demo"


@pytest.mark.parametrize("change", ["mode", "owner"])
def test_changed_mode_or_owner_of_a_live_segment_is_noticed(ns, backend, change):
    from bruce.shm.errors import ForeignSegment

    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
    w.write(demo(1))
    r.read()
    if change == "mode":
        os.chmod(shm_path(ns, "demo"), 0o666)
    else:
        if os.geteuid() != 0:
            pytest.skip("chown to another uid needs root")
        os.chown(shm_path(ns, "demo"), OTHER_UID, -1)
    for seg in (r, w):
        with pytest.raises(ForeignSegment):
            seg.verify()
    time.sleep(0.15)  # > CHECK_NS: the next CHECK_EVERY writes and reads re-check the file (no timing asserted)
    from bruce.shm.segment import CHECK_EVERY

    with pytest.raises(ForeignSegment):
        for k in range(CHECK_EVERY + 1):
            w.write(demo(k))
    with pytest.raises(ForeignSegment):
        for _ in range(CHECK_EVERY + 1):
            r.read()
    r.close()
    w.close(unlink=True)


def test_read_of_a_stopped_writer_mid_write_is_bounded_and_stale(ns, backend):
    """Attack: the writer stops (SIGSTOP) in the middle of a write: the sequence stays odd while it is alive. A read
    must give up and report the segment stale instead of spinning forever (it froze lockstep for 56 s)."""
    code = f"""
import os, struct, sys, time, numpy as np
from bruce.shm import Segment
from bruce.shm import layout as L
w = Segment.create("demo", {DEMO_DTYPE_CODE}, namespace={ns!r})
w.write(np.zeros((), w.dtype))
struct.pack_into("<Q", w._mv, L.OFF_SEQ, w.seq() + 1)  # odd: a write in progress
print("ready", flush=True)
sys.stdin.read()
"""
    import subprocess

    p = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                         env={**os.environ})
    try:
        assert p.stdout.readline().strip() == "ready"
        reader = run_child(f"""
from bruce.shm import Segment, StaleWriter
import numpy as np
r = Segment.attach("demo", {DEMO_DTYPE_CODE}, namespace={ns!r})
try:
    r.read()
    print("read")
except StaleWriter as e:
    print("stale:", e)
""", timeout=30)  # a hang guard only: the old code never returns
        assert reader.stdout.startswith("stale:") and "alive" in reader.stdout, reader.stdout + reader.stderr
    finally:
        p.kill()
        p.wait()


def test_sequence_going_backwards_is_detected_not_waited_on(ns, backend):
    from bruce.shm.errors import SegmentCorrupt

    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
    for k in range(1, 4):
        w.write(demo(k))
    _, seq, _ = r.read()
    assert seq == 6
    struct.pack_into("<Q", w._mv, L.OFF_SEQ, 2)  # rewound behind the writer's back
    with pytest.raises(SegmentCorrupt, match="backwards"):
        r.read()
    r2 = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
    with pytest.raises(SegmentCorrupt, match="rewound"):
        r2.wait_newer(6, timeout=30.0)  # the old code waited the whole timeout for seq 8
    r.close()
    r2.close()
    w.close(unlink=True)


@pytest.mark.parametrize("who", ["reader", "writer"])
def test_truncated_segment_raises_instead_of_sigbus(ns, backend, who):
    """Attack: the segment file is shrunk under the mappings (SIGBUS killed every process that mapped it)."""
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns)
    w.write(demo(1))
    code = f"""
import os, numpy as np
from bruce.shm import Segment, ShmError
if {who!r} == "reader":
    s = Segment.attach("demo", {DEMO_DTYPE_CODE}, namespace={ns!r})
else:
    s = Segment.create("demo", {DEMO_DTYPE_CODE}, namespace={ns!r})
s.read()
os.truncate({shm_path(ns, "demo")!r}, 0)
for op in ("read", "seq", "wait", "write", "status"):
    try:
        if op == "read": s.read()
        elif op == "seq": s.seq()
        elif op == "wait": s.wait_newer(0, timeout=0.01)
        elif op == "write": s.write(np.zeros((), s.dtype))
        else: s.status()
        print(op, "ok")
    except ShmError as e:
        print(op, "corrupt" if "truncated" in str(e) else e)
    except TimeoutError:
        print(op, "timeout")
s.close()
print("done")
"""
    if who == "writer":
        w.close(unlink=False)
    p = run_child(code, timeout=60)
    assert p.returncode == 0, (p.returncode, p.stderr)  # -7 = killed by SIGBUS
    lines = dict(ln.split(" ", 1) for ln in p.stdout.splitlines() if " " in ln)
    assert lines["read"] == "corrupt" and lines["wait"] == "corrupt" and lines["status"] == "corrupt", p.stdout
    if who == "writer":
        assert lines["write"] == "corrupt", p.stdout
    assert "done" in p.stdout
    if who == "reader":
        w.close(unlink=True)


def test_history_ring_returns_every_record_a_late_reader_missed(ns, backend):
    w = Segment.create("demo", DEMO_DTYPE, namespace=ns, history=8)
    r = Segment.attach("demo", DEMO_DTYPE, namespace=ns)
    assert r.history == 8 and r.read_since(0) == []
    for k in range(1, 6):
        w.write(demo(k), t_ns=1000 + k)
    got = r.read_since(0)
    assert [(int(x["counter"]), s, t) for x, s, t in got] == [(k, 2 * k, 1000 + k) for k in range(1, 6)]
    assert [s for _, s, _ in r.read_since(6)] == [8, 10] and r.read_since(10) == []
    for k in range(6, 21):  # 15 more: the ring keeps the last 8
        w.write(demo(k))
    assert [int(x["counter"]) for x, _, _ in r.read_since(10)] == list(range(13, 21))
    assert [s for _, s, _ in r.read_since(10, until=30)] == [26, 28, 30]
    assert list(r.read_since(38)[0][0]["x"]) == [20, 40, 60, 80]  # payload intact
    plain = Segment.create("plain", DEMO_DTYPE, namespace=ns)
    plain.write(demo(1))
    assert plain.history == 0 and plain.read_since(0) == []  # a plain dtype has no ring (schemas have one)
    assert Segment.create("s", schemas.SENSE, namespace=ns).history == schemas.HISTORY
    r.close()
    w.close(unlink=True)
