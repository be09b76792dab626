"""Gamepad input of ``bruce teleop --gamepad``: the mapping, and a real evdev device where the kernel offers uinput."""

from __future__ import annotations

import os

import pytest

from bruce.cli.gamepad import (ABS_RX, ABS_X, ABS_Y, BTN_EAST, BTN_SELECT, BTN_SOUTH, EV_ABS, EV_KEY,
                               GamepadMapper, mapper_for, open_gamepad, user_limits)
from bruce.cli.teleop import apply_key
from bruce.errors import UserError

RANGE = {ABS_X: (-32768, 32767), ABS_Y: (-32768, 32767), ABS_RX: (-32768, 32767)}


def test_sticks_map_to_the_user_limits_with_a_deadzone():
    lim = user_limits()
    m = GamepadMapper(RANGE, lim, deadzone=0.1)
    assert m.event(EV_ABS, ABS_Y, -32768) == {"vx": lim["vx"][1]}     # full forward (up is negative)
    assert m.event(EV_ABS, ABS_Y, 32767) == {"vx": pytest.approx(lim["vx"][0], abs=1e-3)}
    assert m.event(EV_ABS, ABS_Y, 1000) == {"vx": 0.0}                # inside the deadzone: zero
    assert m.event(EV_ABS, ABS_Y, 900) is None                        # no change: nothing to send
    assert m.event(EV_ABS, ABS_X, -32768) == {"vy": lim["vy"][1]}     # left is +vy
    assert m.event(EV_ABS, ABS_RX, -32768) == {"yaw_rate": lim["yaw_rate"][1]}  # left is counter-clockwise
    half = m.event(EV_ABS, ABS_Y, -int(0.55 * 32768))["vx"]
    assert 0.0 < half < lim["vx"][1]


def test_buttons_are_the_teleop_keys():
    m = GamepadMapper(RANGE, user_limits())
    assert m.event(EV_KEY, BTN_SOUTH, 1) == "\r" and m.event(EV_KEY, BTN_SOUTH, 0) is None  # press, not release
    assert apply_key(m.event(EV_KEY, BTN_SELECT, 1), {"walk": 1, "vx": 0.2})["estop"] == 1
    assert apply_key(m.event(EV_KEY, BTN_EAST, 1), {"walk": 1, "vx": 0.2}) == {"walk": 0, "vx": 0.0, "vy": 0.0,
                                                                              "yaw_rate": 0.0}


def test_a_missing_device_is_one_line():
    pytest.importorskip("evdev")
    with pytest.raises(UserError, match="cannot open"):
        open_gamepad("/dev/input/event-none")


@pytest.mark.skipif(not os.path.exists("/dev/uinput"), reason="no /dev/uinput here (kernel without uinput or not "
                    "exposed to this container): the virtual gamepad cannot be created")
def test_a_virtual_gamepad_is_found_and_read():
    evdev = pytest.importorskip("evdev")
    from evdev import AbsInfo, UInput, ecodes

    ai = AbsInfo(value=0, min=-32768, max=32767, fuzz=0, flat=0, resolution=0)
    caps = {ecodes.EV_KEY: [BTN_SOUTH, BTN_EAST, BTN_SELECT],
            ecodes.EV_ABS: [(ABS_X, ai), (ABS_Y, ai), (ABS_RX, ai)]}
    with UInput(caps, name="bruce-test-pad") as ui:
        dev = open_gamepad(ui.device.path)
        m = mapper_for(dev)
        ui.write(EV_ABS, ABS_Y, -32768)
        ui.write(EV_KEY, BTN_SOUTH, 1)
        ui.syn()
        got = []
        while len(got) < 2:
            for ev in dev.read_loop():
                a = m.event(ev.type, ev.code, ev.value)
                if a is not None:
                    got.append(a)
                    break
        dev.close()
    assert got == [{"vx": user_limits()["vx"][1]}, "\r"]
    assert evdev  # imported for the skip above
