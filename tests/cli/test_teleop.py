"""``bruce teleop --keys``: the scripted cockpit writes validated ``user`` records (gait switching included) and
``arms_command`` records (arm poses)."""

from __future__ import annotations

import numpy as np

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


def _arms_command(ns: str):
    r = Segment.attach("arms_command", schemas.ARMS_COMMAND, namespace=ns)
    try:
        return r.read()[0]
    finally:
        r.close()


def _arm_goals(rec) -> np.ndarray:
    return np.array([float(rec[n]) for n in schemas.ARM_JOINTS])


def test_arm_keys_write_poses_and_nudges_to_arms_command(capsys, ns):
    """Issue 25: 8 forward, 9 up, [/] and -/= nudges, 7 held: validated arms_command records (the segment as the
    supervisor leaves it: hold goals, active 0, released); the presets point both upper arms where they say."""
    from bruce.config import load_robot
    from bruce.model.arms import arm_frames, load_arms

    arms = load_arms(load_robot())
    live = Segment.create("sense", schemas.SENSE, namespace=ns)
    Segment.create("user", schemas.USER, namespace=ns, unlink_on_exit=False).close(unlink=False)
    a = Segment.create("arms_command", schemas.ARMS_COMMAND, namespace=ns, unlink_on_exit=False)
    a.write(schemas.ARMS_COMMAND.record(active=0, **dict(zip(schemas.ARM_JOINTS, arms.hold.tolist()))))
    a.close(unlink=False)

    def upper_arms(q) -> list[np.ndarray]:   # direction of each upper arm (+x of the shoulder roll link), base frame
        frames = arm_frames(arms, q)
        return [frames[k][0][:, 0] for k in (1, 4)]

    rc, _, err = _run(capsys, "teleop", "--robot", ns, "--keys", "8")
    assert rc == 0, err
    r = _arms_command(ns)
    assert int(r["active"]) == 1 and int(r["source"]) == int(schemas.Source.TELEOP)
    for d in upper_arms(_arm_goals(r)):
        np.testing.assert_allclose(d, [1, 0, 0], atol=1e-9)      # forward
    rc, _, err = _run(capsys, "teleop", "--robot", ns, "--keys", "9]]=")
    assert rc == 0, err
    up = _arm_goals(_arms_command(ns))
    q = up.copy()
    q[[0, 3]], q[[2, 5]] = 0.0, 0.0
    for d in upper_arms(q):
        np.testing.assert_allclose(d, [0, 0, 1], atol=1e-9)      # up, before the nudges
    np.testing.assert_allclose(up[[0, 2, 3, 5]], [0.2, 0.1, -0.2, -0.1], atol=1e-12)   # mirrored nudges
    rc, _, err = _run(capsys, "teleop", "--robot", ns, "--keys", "7")
    r = _arms_command(ns)
    assert rc == 0 and int(r["active"]) == 0
    np.testing.assert_allclose(_arm_goals(r), arms.hold)
    rc, _, err = _run(capsys, "teleop", "--robot", ns, "--keys=" + "-" * 40)   # from the held posture, into the limit
    assert rc == 0, err
    np.testing.assert_allclose(_arm_goals(_arms_command(ns))[[2, 5]], [arms.lower[2], arms.upper[5]])
    live.close(unlink=True)


def test_arm_key_without_arm_servos_is_one_line(capsys, ns):
    live = Segment.create("sense", schemas.SENSE, namespace=ns)
    Segment.create("user", schemas.USER, namespace=ns, unlink_on_exit=False).close(unlink=False)
    rc, _, err = _run(capsys, "teleop", "--robot", ns, "--keys", "w8")
    assert rc == 2 and err.strip().count("\n") == 0 and "no arms_command segment" in err
    assert abs(float(_user(ns)["vx"]) - 0.05) < 1e-9          # the user keys still work
    live.close(unlink=True)
