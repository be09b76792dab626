"""``bruce teleop --keys``: the scripted cockpit writes validated ``user`` records (gait switching included)."""

from __future__ import annotations

from bruce.cli.main import main
from bruce.cli.teleop import apply_key
from bruce.control.gaits import GAIT_NAMES, gait_id
from bruce.shm import Segment
from bruce.shm import schemas
from tests.shm.test_helpers import ns  # noqa: F401 (fixture)


def _run(capsys, *args: str) -> tuple[int, str, str]:
    try:
        rc = main(list(args))
    except SystemExit as e:
        rc = int(e.code or 0)
    out, err = capsys.readouterr()
    return rc, out, err


def _user(ns: str):
    r = Segment.attach("user", schemas.USER, namespace=ns)
    try:
        return r.read()[0]
    finally:
        r.close()


def test_gait_key_cycles_through_every_named_gait():
    cur: dict = {}
    seen = []
    for _ in range(len(GAIT_NAMES) + 1):
        cur = apply_key("g", cur)
        seen.append(cur["gait"])
    assert seen == [gait_id(n) for n in GAIT_NAMES] + [gait_id(GAIT_NAMES[0])]


def test_keys_write_walk_velocity_and_gait(capsys, ns):
    live = Segment.create("sense", schemas.SENSE, namespace=ns)   # a live stack process
    w = Segment.create("user", schemas.USER, namespace=ns, unlink_on_exit=False)   # what a stack leaves in place
    w.write(schemas.USER.record(mode=int(schemas.UserMode.STAND)))
    w.close(unlink=False)
    rc, _, err = _run(capsys, "teleop", "--robot", ns, "--keys", "gg\\rww")
    assert rc == 0, err
    r = _user(ns)
    assert int(r["gait"]) == gait_id("run") and int(r["walk"]) == 1
    assert abs(float(r["vx"]) - 0.1) < 1e-9 and int(r["source"]) == int(schemas.Source.TELEOP)
    # each request beyond the user segment's limits is refused with one line; nothing out of range is written
    rc, _, err = _run(capsys, "teleop", "--robot", ns, "--keys", "w" * 12)     # 0.1 + 8 x 0.05 = 0.5, then 4 more
    lines = err.strip().splitlines()
    assert rc == 2 and len(lines) == 4 and all(ln.startswith("rejected: user.vx") for ln in lines)
    assert float(_user(ns)["vx"]) == 0.5
    live.close(unlink=True)


def test_no_stack_is_one_line_error(capsys, ns):
    rc, _, err = _run(capsys, "teleop", "--robot", ns, "--keys", "w")
    assert rc == 2 and "no running stack" in err and err.strip().count("\n") == 0


def test_teleop_whose_stack_went_away_says_so_and_writes_nothing(capsys, ns):
    """Attack: after a stack restart teleop wrote into a dead segment and still showed "ok"."""
    live = Segment.create("sense", schemas.SENSE, namespace=ns)
    Segment.create("user", schemas.USER, namespace=ns, unlink_on_exit=False).close(unlink=False)
    rc, _, err = _run(capsys, "teleop", "--robot", ns, "--keys", "w")
    assert rc == 0, err
    live.close(unlink=True)  # the stack stops: no live writer left, its user segment stays behind
    rc, _, err = _run(capsys, "teleop", "--robot", ns, "--keys", "w")
    assert rc == 2 and "no running stack" in err and err.strip().count("\n") == 0


def test_teleop_estop_key_latches_the_estop(capsys, ns):
    from bruce.shm.estop import read

    live = Segment.create("sense", schemas.SENSE, namespace=ns)
    Segment.create("user", schemas.USER, namespace=ns, unlink_on_exit=False).close(unlink=False)
    rc, _, err = _run(capsys, "teleop", "--robot", ns, "--keys", "x")
    assert rc == 0, err
    rec = read(ns)
    assert rec is not None and int(rec["latched"]) == 1 and int(rec["source"]) == int(schemas.Source.TELEOP)
    assert int(_user(ns)["estop"]) == 1
    live.close(unlink=True)


def test_stack_gone_is_noticed_while_teleop_runs(ns):
    from bruce.cli.teleop import stack_gone
    from bruce.shm.names import shm_path
    import os

    live = Segment.create("sense", schemas.SENSE, namespace=ns)
    w = Segment.create("user", schemas.USER, namespace=ns, unlink_on_exit=False)
    assert stack_gone(ns, w) == ""
    os.unlink(shm_path(ns, "user"))  # the stack restarts: its user segment is a new file
    Segment.create("user", schemas.USER, namespace=ns, unlink_on_exit=False).close(unlink=False)
    assert "replaced" in stack_gone(ns, w)
    w.close()
    w = Segment.create("user", schemas.USER, namespace=ns, unlink_on_exit=False)
    live.close(unlink=True)
    assert "no process" in stack_gone(ns, w)
    w.close()
