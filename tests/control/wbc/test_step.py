"""Closed loop in MuJoCo: a single-stance step in place (left foot lifted 2 cm for 0.3 s and put back).

Exercises the phase switches (task weights and force bounds blended over transition.ramp_s), the swing-ankle task
and the swing-leg IK compensation. BRUCE's line feet cannot balance on one foot for long (no roll moment at the
contact), so single stance is kept as short as a walking step.
"""

from __future__ import annotations

import mujoco
import numpy as np

from bruce.control.rotations import log3
from bruce.enums import Phase
from tests.mj_harness import Loop

T0, TS, H = 1.6, 0.3, 0.02


def _smooth(s):
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3 - 2 * s)


def test_step_in_place(robot):
    loop = Loop(robot)
    loop.tick()
    mid_r = loop.est.out.p_wm[0].copy()

    def fn(t, o, ref):
        r0 = loop.ref0
        s = _smooth((t - 0.5) / 1.0)       # shift the CoM 70 % toward the right foot
        ref.p_com[:2] = (1 - s) * r0.p_com[:2] + s * (0.3 * r0.p_com[:2] + 0.7 * mid_r[:2])
        if T0 <= t < T0 + TS:
            ref.phase = int(Phase.RIGHT_STANCE)
            ph = np.pi * (t - T0) / TS
            ref.p_ankle[1] = r0.p_ankle[1] + [0.0, 0.0, H * np.sin(ph) ** 2]
            ref.v_ankle[1] = [0.0, 0.0, H * np.sin(2 * ph) * np.pi / TS]
        else:
            ref.phase = int(Phase.DOUBLE)
            ref.p_ankle[1] = r0.p_ankle[1]
            ref.v_ankle[1] = 0.0
        if t >= T0 + TS:                    # and back to the middle over 0.5 s
            b = _smooth((t - T0 - TS) / 0.5)
            ref.p_com[:2] = (1 - b) * ref.p_com[:2] + b * r0.p_com[:2]

    loop.ref_fn = fn
    sid = mujoco.mj_name2id(loop.drv.model, mujoco.mjtObj.mjOBJ_SITE, "ankle_l")
    ank, ref_a = [], []
    for _ in range(int(3.5 / 0.002)):
        loop.tick()
        ank.append(loop.drv.data.site_xpos[sid].copy())
        ref_a.append(loop.ref.p_ankle[1].copy())
    log = loop.log.arrays()
    t = log["t"][1:]                       # ank[k] is measured after the tick at log t[k + 1]
    ank, ref_a = np.array(ank), np.array(ref_a)
    swing = (t >= T0 + 0.05) & (t < T0 + TS)
    assert (ank[swing, 2] - ank[0, 2]).max() > 0.015                  # the foot really lifted
    err = np.abs(ank[swing] - ref_a[swing]).max(axis=0)
    assert err[2] < 0.005 and err[:2].max() < 0.015
    fz = log["f_mj"][1:, :, 2]
    mid_swing = (t > T0 + 0.05) & (t < T0 + TS - 0.05)
    assert np.all(fz[mid_swing, 2:] == 0.0)                            # left foot off the ground
    assert np.all(fz[t > T0 + TS + 0.5, 2:] > 1.0)                      # and back on it
    tilt = np.degrees([np.linalg.norm(log3(R)) for R in log["R_true"]])
    assert tilt.max() < 5.0
    assert not np.any(log["fallback"])
    assert np.linalg.norm(log["com_true"][-1, :2] - log["com_true"][0, :2]) < 0.01
    # no chatter: the feed-forward torque changes smoothly tick to tick, also across the phase switches
    assert np.abs(np.diff(log["tau"], axis=0)).max() < 5.0


def test_drop_from_two_centimetres(robot):
    """Both feet off the ground at the start (2 cm free fall), phase double stance: with the contact gate on
    (``qp.gate_contacts``) the QP does not push on missing ground; BRUCE lands and stands, every command finite."""
    import dataclasses

    from bruce.control.wbc import WholeBodyController, load_wbc_params

    wbc = WholeBodyController(robot, dataclasses.replace(load_wbc_params(), gate_contacts=True))
    loop = Loop(robot, controller=wbc, start_height_margin=0.02)
    log = loop.run(1.5)
    assert np.all(log["f_mj"][:5, :, 2] == 0.0)                       # really airborne at first
    tilt = np.degrees([np.linalg.norm(log3(R)) for R in log["R_true"]])
    assert tilt.max() < 5.0
    assert np.all(np.isfinite(log["tau"]))
    assert np.all(log["f_mj"][-50:, :, 2] > 1.0)
