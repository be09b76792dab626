"""bruce.hw.mit_can: the MIT CAN protocol's edges (NaN never sent as garbage, the special frames, the firmware
variants' rules, the quantisation).

(Command/reply round trips, clamping and the zero command's bytes in both rounding rules are asserted by
tests/hw/test_bear_protocol.py::test_mit_pack_roundtrip_and_clamp and ::test_mit_reply_roundtrip.)"""

from __future__ import annotations

import pytest

from bruce.hw import mit_can as mc

LIM = mc.MitLimits(12.5, 45.0, 500.0, 5.0, 18.0, 40.0, truncate=False)


def test_nan_is_sent_as_the_bottom_of_the_range():
    assert mc.float_to_uint(float("nan"), -1.0, 1.0, 12) == 0
    p, v, kp, kd, t = mc.unpack_command(LIM, mc.pack_command(LIM, float("nan"), 0.0, float("nan"), 0.0, 0.0))
    assert p == -12.5 and kp == 0.0          # the bottom: a NaN gain is zero stiffness, never a wild value


def test_quantisation_and_rounding_rules():
    assert mc.resolution(-1.0, 1.0, 12) == pytest.approx(2 / 4095)
    assert mc.float_to_uint(1.0, -1.0, 1.0, 12) == 4095 and mc.float_to_uint(-5.0, -1.0, 1.0, 12) == 0
    x = -1.0 + 2.6 * 2 / 4095                                  # 2.6 steps above the bottom
    assert mc.float_to_uint(x, -1.0, 1.0, 12) == 3
    assert mc.float_to_uint(x, -1.0, 1.0, 12, truncate=True) == 2
    assert mc.uint_to_float(4095, -1.0, 1.0, 12) == 1.0


def test_special_frames_and_variants():
    assert {mc.SPECIAL[k] for k in (mc.ENTER_MOTOR_MODE, mc.EXIT_MOTOR_MODE, mc.SET_ZERO)} == {"enter", "exit", "zero"}
    assert all(len(k) == 8 and k[:7] == b"\xff" * 7 for k in mc.SPECIAL)
    orig, cur = mc.VARIANTS["mini-cheetah"], mc.VARIANTS["current-reply"]
    assert (orig.reply_field, orig.truncate, orig.store_before_enter, orig.extended_ids) == ("torque", True, False,
                                                                                            False)
    assert (cur.reply_field, cur.truncate, cur.store_before_enter, cur.extended_ids) == ("current", False, True, True)


def test_a_command_of_the_wrong_length_is_refused():
    with pytest.raises(ValueError, match="8 bytes"):
        mc.unpack_command(LIM, bytes(6))
    with pytest.raises(ValueError, match="'torque' or 'current'"):
        mc.unpack_reply(LIM, bytes(6), "volts")
