"""The gain-monitor component inline, and the monitor process over a real blackboard namespace."""

from __future__ import annotations

import os
import subprocess
import sys
import uuid

import numpy as np
import pinocchio as pin

from bruce.analysis.bruce_gains import BruceGains, configuration, named_poses
from bruce.shm.schemas import GAINS, JOINTS, STATE


def _state_joints(robot, pose="crouch", rpy=(0.1, -0.05, 0.3)):
    th = np.tile(named_poses(robot)[pose], 2)
    quat = pin.Quaternion(pin.utils.rpyToMatrix(*rpy)).coeffs()
    st = STATE.record(valid=1, t_ns=123456789, q_model=np.r_[np.zeros(3), quat, th])
    jt = JOINTS.record(q=th)
    return st, jt, configuration(th, quat)


def test_component_step_inline(robot):
    from bruce.threads.gain_monitor import GainMonitorComponent

    comp = GainMonitorComponent(robot)
    comp.warmup()
    st, jt, q = _state_joints(robot)
    rec = comp.step(0, 0.0, {"state": st, "joints": jt})["gains"]
    assert rec.dtype == GAINS.dtype and rec["valid"] == 1 and rec["t_ns"] == 123456789
    ref = BruceGains(robot).compute(q)
    for i, leg in enumerate(("r", "l")):
        np.testing.assert_allclose(rec["G"][i], ref[leg].G, rtol=1e-12)
        np.testing.assert_allclose(rec["norms"][i], ref[leg].norms, rtol=1e-12)
        np.testing.assert_allclose(rec["c"][i], ref[leg].c, rtol=1e-12)
    # missing, unconverged or non-finite inputs give valid = 0
    assert comp.step(1, 0.0, {"state": None, "joints": jt})["gains"]["valid"] == 0
    st0 = st.copy()
    st0["valid"] = 0
    assert comp.step(2, 0.0, {"state": st0, "joints": jt})["gains"]["valid"] == 0
    jbad = jt.copy()
    jbad["q"][3] = np.nan
    assert comp.step(3, 0.0, {"state": st, "joints": jbad})["gains"]["valid"] == 0


def test_monitor_process_publishes_gains(robot):
    from bruce.shm import Segment

    ns = f"tgains{uuid.uuid4().hex[:8]}"
    st, jt, q = _state_joints(robot)
    ws = Segment.create("state", STATE, namespace=ns)
    wj = Segment.create("joints", JOINTS, namespace=ns)
    proc = subprocess.Popen([sys.executable, "-m", "bruce.threads.gain_monitor", "--robot", ns,
                             "--duration", "60", "--max-age", "30"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        ws.write(st)
        wj.write(jt)
        r = Segment.attach("gains", GAINS, namespace=ns, timeout=60.0)
        rec, seq, _ = r.read()
        for _ in range(200):  # the first records may predate our inputs
            if seq and rec["valid"]:
                break
            rec, seq, _ = r.wait_newer(seq, timeout=30.0)
        assert rec["valid"] == 1
        ref = BruceGains(robot).compute(q)
        np.testing.assert_allclose(rec["G"][1], ref["l"].G, rtol=1e-12)
        np.testing.assert_allclose(rec["norms"][0], ref["r"].norms, rtol=1e-12)
        # the state segment goes away -> the monitor publishes valid = 0
        ws.close(unlink=True)
        for _ in range(200):
            rec, seq, _ = r.wait_newer(seq, timeout=30.0)
            if not rec["valid"]:
                break
        assert rec["valid"] == 0
        r.close()
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=30)
        for w in (ws, wj):
            if not w.closed:
                w.close(unlink=True)
    assert proc.returncode == 0, err
    assert not [f for f in os.listdir("/dev/shm") if ns in f]  # the monitor unlinked its segment
