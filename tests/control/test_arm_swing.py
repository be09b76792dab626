"""The arms' behaviour rules (issue 25, bruce.control.arm_swing): the swing from the walking plan, the safe state on
the verdict, the config's parsing. Kernel level: plan records built by hand, the arms' kinematics for the sign."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from bruce.control.arm_swing import (
    PITCH,
    ArmSafety,
    ArmSwing,
    foot_separation,
    forward_signs,
    load_arm_behaviour,
)
from bruce.errors import ConfigError
from bruce.model.arms import arm_links_in_base, composite, load_arms
from bruce.shm.schemas import PLAN


def _plan(stance: int, stance_xy=(0.0, 0.08), swing_xy=(0.05, -0.08), v_swing=(0.0, 0.0), yaw=0.0) -> np.void:
    rec = PLAN.zeros()
    rec["stance_leg"] = stance
    rec["p_w_stance"][:2] = stance_xy
    rec["p_w_swing_ref"][:2] = swing_xy
    rec["v_w_swing_ref"][:2] = v_swing
    rec["yaw_ref"] = yaw
    return rec


@pytest.fixture
def on(robot):
    beh = load_arm_behaviour()
    return dataclasses.replace(beh.swing, enabled=True), load_arms(robot)


def test_the_config_parses_and_refuses_typos_and_bad_values(tmp_path):
    beh = load_arm_behaviour()
    assert isinstance(beh.swing.enabled, bool) and beh.swing.max_amplitude_rad > 0
    good = (tmp_path / "ok.toml")
    good.write_text("[swing]\nenabled = true\ngain_rad_per_m = 3.0\nmax_amplitude_rad = 0.2\nlead_s = 0.0\n"
                    "rate_limit_rad_s = 5.0\nmodel_tol_rad = 0.01\n[safe]\ntorque_off = false\n")
    b = load_arm_behaviour(str(good))
    assert b.swing.gain_rad_per_m == 3.0 and b.safe_torque_off is False
    for bad, why in ((good.read_text().replace("lead_s", "lead"), "lead"),
                     (good.read_text().replace("enabled = true", "enabled = 1"), "enabled"),
                     (good.read_text().replace("= 0.2", "= -0.2"), "max_amplitude_rad"),
                     (good.read_text().replace("[safe]\ntorque_off = false\n", ""), "safe")):
        p = tmp_path / "bad.toml"
        p.write_text(bad)
        with pytest.raises(ConfigError, match=why):
            load_arm_behaviour(str(p))


def test_the_foot_separation_follows_the_plan_and_its_heading():
    assert foot_separation(None, 0.0) == 0.0
    assert foot_separation(_plan(-1), 0.0) == 0.0                          # double support / flight
    assert foot_separation(_plan(1), 0.0) == pytest.approx(0.05)          # left stance: the right foot 5 cm ahead
    assert foot_separation(_plan(0, swing_xy=(0.05, 0.08), stance_xy=(0.0, -0.08)), 0.0) == pytest.approx(-0.05)
    assert foot_separation(_plan(1, v_swing=(0.5, 0.0)), 0.1) == pytest.approx(0.10)   # read lead_s ahead
    # heading 90 deg: "ahead" is +y of the world
    assert foot_separation(_plan(1, stance_xy=(0.08, 0.0), swing_xy=(-0.08, 0.04), yaw=np.pi / 2), 0.0) == \
        pytest.approx(0.04)
    bad = _plan(1)
    bad["p_w_swing_ref"][0] = np.nan
    assert foot_separation(bad, 0.0) == 0.0


def test_each_arm_swings_against_the_leg_on_its_side(on):
    params, arms = on
    assert forward_signs(arms).tolist() == [1.0, -1.0]
    sw = ArmSwing(dataclasses.replace(params, rate_limit_rad_s=1e3), arms)
    off = sw.step(_plan(1, swing_xy=(0.02, -0.08)), 0.002)                # right foot 2 cm ahead
    assert np.count_nonzero(off) == 2 and set(np.flatnonzero(off)) == set(PITCH)
    assert abs(off[0]) == pytest.approx(params.gain_rad_per_m * 0.02)
    com = [composite(arm_links_in_base(arms, q)[3 * k:3 * k + 3]).com[0] for q in (arms.hold, arms.hold + off)
           for k in (0, 1)]
    assert com[2] < com[0] and com[3] > com[1]      # the right arm's COM goes back, the left arm's forward
    # the amplitude bound and the slew
    big = ArmSwing(params, arms)
    assert abs(big.step(_plan(1, swing_xy=(0.5, -0.08)), 1.0)[0]) == pytest.approx(params.max_amplitude_rad)
    slow = ArmSwing(params, arms)
    assert abs(slow.step(_plan(1, swing_xy=(0.5, -0.08)), 0.002)[0]) == pytest.approx(params.rate_limit_rad_s * 0.002)
    assert slow.max_abs == pytest.approx(params.rate_limit_rad_s * 0.002)
    # off: nothing moves
    assert not ArmSwing(dataclasses.replace(params, enabled=False), arms).step(_plan(1), 1.0).any()


def test_the_safe_state_latches_on_the_verdict():
    q0, q1 = np.full(6, 0.1), np.full(6, 0.3)
    s = ArmSafety(torque_off=True)
    assert not s.update(False, q0) and s.torque_on and s.goals(q1) is q1
    assert s.update(True, q0) and not s.torque_on
    assert s.update(False, q1) and not s.torque_on                       # latched until the stack restarts
    hold = ArmSafety(torque_off=False)
    hold.update(True, q0)
    assert hold.torque_on and np.array_equal(hold.goals(q1), q0)         # frozen where the arms were

