"""bruce view / bruce.viz without a browser: geometry = simulator, URDF = kinematics, fields, the scene's update,
replay of a recording, CLI errors."""

from __future__ import annotations

import os
import threading
import time
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from bruce.shm import Segment, schemas
from bruce.viz.geometry import RobotPoser, quat_wxyz, rot_z, support_polygon


def _random_state(rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    from scipy.spatial.transform import Rotation

    return (rng.uniform(-1, 1, 3), Rotation.from_euler("xyz", rng.uniform(-0.5, 0.5, 3)).as_matrix(),
            rng.uniform(-0.6, 0.6, 10))


def test_primitives_posed_like_mujoco(robot):
    """Every link and primitive of the view sits where MuJoCo (the simulator with arm bodies) puts it, at random
    poses of the legs and the arms; without arm angles the arms are at the held posture (the lumped default)."""
    import mujoco

    from bruce.model.arms import load_arms
    from bruce.model.mjcf import build_mujoco_model

    poser = RobotPoser(robot)
    m = build_mujoco_model(robot, floor=False, arms=True)
    d = mujoco.MjData(m)
    assert {p.name for p in poser.primitives} == {m.geom(i).name for i in range(m.ngeom)}
    assert {"shoulder_roll_r_limb", "elbow_l_limb"} <= {p.name for p in poser.primitives}
    hold = load_arms(robot).hold
    rng = np.random.default_rng(1)
    for k in range(5):
        p, R, q = _random_state(rng)
        q_arms = None if k == 0 else rng.uniform(-1.5, 1.5, 6)
        d.qpos[:3], d.qpos[3:7], d.qpos[7:17] = p, quat_wxyz(R), q
        d.qpos[17:23] = hold if q_arms is None else q_arms
        mujoco.mj_kinematics(m, d)
        poses = poser.link_poses(p, R, q, q_arms)
        for pr in poser.primitives:
            g = m.geom(pr.name).id
            pl, Rl = poses[pr.link]
            np.testing.assert_allclose(pl + Rl @ pr.p, d.geom_xpos[g], atol=1e-12)
            np.testing.assert_allclose(Rl @ pr.R, d.geom_xmat[g].reshape(3, 3), atol=1e-12)


def test_foot_points_match_pinocchio_frames(robot):
    import pinocchio as pin

    from bruce.model.pin_model import build_model

    poser = RobotPoser(robot)
    model = build_model(robot)
    data = model.createData()
    p, R, q = _random_state(np.random.default_rng(2))
    qm = np.r_[p, pin.Quaternion(R).coeffs(), q]
    pin.framesForwardKinematics(model, data, qm)
    poses = poser.link_poses(p, R, q)
    for leg in ("r", "l"):
        f = model.getFrameId(f"ankle_{leg}")
        np.testing.assert_allclose(poses[f"ankle_{leg}"][0] + poses[f"ankle_{leg}"][1] @ model.frames[f].placement.translation,
                                   data.oMf[f].translation, atol=1e-12)


def test_urdf_composes_to_the_kinematics(robot):
    """The generated URDF (origins, revolute z axes) gives the same link poses as the model."""
    from bruce.viz.urdf import build_urdf

    poser = RobotPoser(robot)
    root = ET.fromstring(build_urdf(robot).split("\n", 1)[1])
    assert len(root.findall("link")) == 1 + 10 + 6 and len(root.findall("joint")) == 10 + 6

    def rpy_R(r, pch, y):
        cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(pch), np.sin(pch), np.cos(y), np.sin(y)
        Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
        Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        return Rz @ Ry @ Rx

    rng = np.random.default_rng(3)
    p, R, q = _random_state(rng)
    q_arms = rng.uniform(-1.5, 1.5, 6)
    qq = np.r_[q, q_arms]
    index = {ln.name: ln.q_index for ln in poser.links}
    frames = {"base": (p, R)}
    for j in root.findall("joint"):
        o = j.find("origin")
        xyz = np.array([float(v) for v in o.get("xyz").split()])
        Ro = rpy_R(*[float(v) for v in o.get("rpy").split()])
        assert j.find("axis").get("xyz") == "0 0 1" and j.get("type") == "revolute"
        parent, child = j.find("parent").get("link"), j.find("child").get("link")
        pp, Rp = frames[parent]
        frames[child] = (pp + Rp @ xyz, Rp @ Ro @ rot_z(qq[index[child]]))
    for name, (pw, Rw) in poser.link_poses(p, R, q, q_arms).items():
        np.testing.assert_allclose(frames[name][0], pw, atol=1e-7)
        np.testing.assert_allclose(frames[name][1], Rw, atol=1e-7)
    elbow = root.find("joint[@name='elbow_r_joint']/limit")
    assert (float(elbow.get("lower")), float(elbow.get("upper"))) == (-2.3, 2.3)   # [arms] lower_r / upper_r
    torso = [v for v in root.iter("visual") if v.get("name") == "torso"][0]
    np.testing.assert_allclose([float(x) for x in torso.find("geometry/box").get("size").split()],
                               2 * np.asarray(robot.geometry.get("torso_box_half", [0.05, 0.07, 0.09])))


def test_support_polygon():
    feet = np.zeros((2, 4, 3))
    feet[0, 0, :2], feet[0, 1, :2] = [0.05, -0.1], [-0.03, -0.1]   # right toe, heel
    feet[1, 0, :2], feet[1, 1, :2] = [0.05, 0.1], [-0.03, 0.1]
    both = support_polygon(feet, np.array([1, 1, 1, 1]), 0.01)
    assert len(both) == 4
    xs, ys = both[:, 0], both[:, 1]
    assert np.isclose(xs.min(), -0.03) and np.isclose(xs.max(), 0.05)
    assert np.isclose(ys.min(), -0.11) and np.isclose(ys.max(), 0.11)
    area = 0.5 * np.sum(xs * np.roll(ys, -1) - np.roll(xs, -1) * ys)
    assert area > 0 and np.isclose(area, 0.08 * 0.22)               # counter-clockwise
    right = support_polygon(feet, np.array([1, 1, 0, 0]), 0.01)
    assert np.all(right[:, 1] < 0) and len(right) == 4
    assert len(support_polygon(feet, np.array([1, 0, 0, 0]), 0.01)) == 2   # a line contact
    assert len(support_polygon(feet, np.zeros(4), 0.01)) == 0


def test_fields():
    from bruce.errors import UserError
    from bruce.viz.fields import parse_field

    f = parse_field("state.p_wcom[2]")
    assert f.value({"state": schemas.STATE.record(p_wcom=[0, 0, 0.37])}) == pytest.approx(0.37)
    assert f.value({}) is None and f.unit == "m"
    assert parse_field("plan.phase").value({"plan": schemas.PLAN.record(phase=2)}) == 2.0
    assert parse_field("state.p_w_foot[1,0,2]").index == (1, 0, 2)
    for bad in ("state.p_wcom", "state.p_wcom[3]", "state.nope", "nope.x", "state p_wcom", "supervisor.name[0]"):
        with pytest.raises(UserError):
            parse_field(bad)


@pytest.fixture
def server():
    viser = pytest.importorskip("viser")
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def _walking_state(k: int) -> np.void:
    st = schemas.STATE.record(tick=k, t_ns=k * 2_000_000, p_wb=[0.001 * k, 0, 0.42], valid=1,
                              p_wcom=[0.001 * k, 0, 0.35 + 0.01 * np.sin(k / 50)], contact=[1, 1, 0, 0])
    st["q_model"][:3] = st["p_wb"]
    st["q_model"][7:] = 0.2 * np.sin(k / 30 + np.arange(10))
    return st


def test_view_update_moves_scene_and_status(robot, server):
    from bruce.viz.fields import parse_field
    from bruce.viz.view import ViewApp

    app = ViewApp(robot, server, [parse_field("state.p_wcom[2]")])
    assert "waiting for" in app.status.content
    st = _walking_state(100)
    pl = schemas.PLAN.record(phase=1, step_count=7, p_w_target=[0.2, 0.05, 0.0], p_w_swing_ref=[0.1, 0.05, 0.03])
    app.update({"state": st, "plan": pl})
    assert "CoM height: 0.3591 m" in app.status.content and "steps: 7" in app.status.content
    assert "contacts: toe_r heel_r" in app.status.content
    poses = app.poser.link_poses(st["p_wb"], st["R_wb"], st["q_model"][7:])
    for name, (p, R) in poses.items():
        np.testing.assert_allclose(app.links[name].position, p, atol=1e-6)
    np.testing.assert_allclose(app.world.position, [-0.1, 0, 0], atol=1e-12)     # follow: base over the origin
    np.testing.assert_allclose(app.target.position, [0.2, 0.05, 0.0])
    on, off = app.feet[2]            # toe_l: not in contact
    assert not on.visible and off.visible
    assert app.support.visible
    assert "arms: held posture" in app.status.content
    arms = schemas.ARMS.record(q=[0.3, 1.2, 0.8, -0.3, -1.2, -0.8], q_goal=[0.3, 1.2, 0.8, -0.3, -1.2, -0.7],
                               torque_on=1)
    app.update({"state": st, "arms": arms})     # the arms follow the arms segment
    poses = app.poser.link_poses(st["p_wb"], st["R_wb"], st["q_model"][7:], arms["q"])
    held = app.poser.link_poses(st["p_wb"], st["R_wb"], st["q_model"][7:])
    np.testing.assert_allclose(app.links["elbow_l"].position, poses["elbow_l"][0], atol=1e-6)
    np.testing.assert_allclose(app.links["elbow_l"].wxyz, quat_wxyz(poses["elbow_l"][1]), atol=1e-6)
    assert np.linalg.norm(poses["elbow_l"][0] - held["elbow_l"][0]) > 0.01
    assert "arms: torque on, max tracking error 0.100 rad" in app.status.content
    app.follow.value = False
    app.update({"state": _walking_state(101)})
    np.testing.assert_allclose(app.world.position, [0, 0, 0])
    assert [len(ts) for _, _, ts, _ in app.plots] == [2]
    app.new_field.value = "state.nope"        # the page's "plot a field" box
    app._add_from_gui()
    assert "nope" in app.field_error.content and len(app.plots) == 1
    app.new_field.value = "state.v_wcom[0]"
    app._add_from_gui()
    assert len(app.plots) == 2 and app.field_error.content == ""


def test_replay_of_a_recording(robot, server, tmp_path):
    """A recording made by bruce's recorder plays back in the view: seek, play to the end, pause; the recorded arm
    angles move the arms."""
    from bruce.log.recorder import start_recorder
    from bruce.viz.fields import parse_field
    from bruce.viz.source import ReplaySource
    from bruce.viz.view import ViewApp, run_replay

    ns = f"tviewrep{os.getpid()}"
    path = str(tmp_path / "walk.mcap")
    seg = Segment.create("state", schemas.STATE, namespace=ns)
    arms = Segment.create("arms", schemas.ARMS, namespace=ns)

    def arm_rec(k: int) -> np.void:      # the elbows bend with k (100 Hz, as the arms process)
        return schemas.ARMS.record(tick=k, t_ns=k * 2_000_000, q=[0, 1.57, 0.005 * k, 0, -1.57, -0.005 * k])

    try:
        seg.write(_walking_state(0), t_ns=0)
        arms.write(arm_rec(0), t_ns=0)
        rec = start_recorder(ns, path, ["state", "arms"], process=False)
        stats = rec.recorder.stats["state"]
        arm_stats = rec.recorder.stats["arms"]
        for k in range(1, 301):           # 0.6 s of simulated time at 500 Hz
            seg.write(_walking_state(k), t_ns=k * 2_000_000)
            if k % 5 == 0:
                arms.write(arm_rec(k), t_ns=k * 2_000_000)
            # the writer is paced by the recorder (the blackboard keeps the latest record only): each record is
            # recorded before the next is written, however slowly the recorder thread is scheduled. The deadline
            # only guards against a hang; it is not a timing assertion.
            deadline = time.monotonic() + 30
            while ((stats.last_seq < seg.seq() or arm_stats.last_seq < arms.seq())
                   and time.monotonic() < deadline):
                time.sleep(0.0002)
        rec.stop()
        assert stats.gaps == 0 and stats.messages == 301
        assert arm_stats.gaps == 0 and arm_stats.messages == 61
    finally:
        seg.close(unlink=True)
        arms.close(unlink=True)
    src = ReplaySource(path)
    assert src.duration == pytest.approx(0.6, abs=0.01)
    assert int(src.at(0.3)["state"]["tick"]) == pytest.approx(150, abs=2)
    assert int(src.at(99.0)["state"]["tick"]) == 300
    assert float(src.at(0.3)["arms"]["q"][2]) == pytest.approx(0.75)      # the arms record of tick 150
    app = ViewApp(robot, server, [parse_field("state.p_wcom[2]")], replay_duration=src.duration)
    ctl = app.replay
    ctl["speed"].value = 4.0
    stop = threading.Event()
    th = threading.Thread(target=run_replay, args=(app, src, 50.0, stop), daemon=True)
    th.start()
    try:
        deadline = time.monotonic() + 30
        while ctl["play"].value and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not ctl["play"].value, "replay did not reach the end"
        assert float(ctl["time"].value) == pytest.approx(src.duration, abs=0.01)
        assert "t: 0.6" in app.status.content
        ctl["time"].value = 0.1           # seek while paused
        deadline = time.monotonic() + 10
        while "t: 0.100" not in app.status.content and time.monotonic() < deadline:
            time.sleep(0.05)
        assert "t: 0.100" in app.status.content
        snap = src.at(0.1)    # the scene shows the recorded elbow angle (tick 50: 0.25 rad)
        want = app.poser.link_poses(snap["state"]["p_wb"], snap["state"]["R_wb"], snap["state"]["q_model"][7:],
                                    snap["arms"]["q"])
        app.follow.value = False
        app.update(snap, 0.1)
        np.testing.assert_allclose(app.links["elbow_r"].wxyz, quat_wxyz(want["elbow_r"][1]), atol=1e-6)
    finally:
        stop.set()
        th.join(5)
    from tests.conftest import run_cli

    r = run_cli("view", "--replay", path, "--port", "0", "--duration", "0.5", timeout=120)
    assert r.returncode == 0 and path in r.stdout, r.stderr


def test_cli_errors(cli, tmp_path):
    pytest.importorskip("viser")
    r = cli("view", "--plot", "state.p_wcom[7]", timeout=120)
    assert r.returncode == 2 and "shape" in r.stderr
    r = cli("view", "--replay", str(tmp_path / "missing.mcap"), timeout=120)
    assert r.returncode == 2 and "no such file" in r.stderr
    r = cli("view", "--robot", f"tviewcli{os.getpid()}", "--port", "0", "--duration", "0.5", timeout=120)
    assert r.returncode == 0 and "http://127.0.0.1:" in r.stdout, r.stderr
