"""Gamepad input for ``bruce teleop --gamepad`` (Linux evdev): the vendor stack's main operator input.

The mapping is pure (:class:`GamepadMapper`: input events in, requested ``user`` fields out); teleop validates and
writes them exactly as it does for keys. Layout (an Xbox-style pad as the kernel names its controls):

- left stick: forward/backward (``vx``) and sideways (``vy``), proportional up to the ``user`` segment's limits;
- right stick, horizontal: yaw rate (``yaw_rate``, left = counter-clockwise);
- A (south): walk / stand;  B (east): STOP (zero velocity, stand);  Y (north): next gait;  X (west): stand mode;
- Select/Back or the guide button: e-stop (latched, as the ``x`` key).

A stick inside ``deadzone`` (a fraction of its travel) reads zero, so a pad at rest commands nothing.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping

# Linux input event ABI (include/uapi/linux/input-event-codes.h): stable kernel constants.
EV_KEY, EV_ABS = 1, 3
ABS_X, ABS_Y, ABS_RX = 0, 1, 3
BTN_SOUTH, BTN_EAST, BTN_NORTH, BTN_WEST = 0x130, 0x131, 0x133, 0x134
BTN_SELECT, BTN_MODE = 0x13A, 0x13C

AXES = {ABS_Y: ("vx", -1.0), ABS_X: ("vy", -1.0), ABS_RX: ("yaw_rate", -1.0)}
"""Axis code -> (user field, sign): the kernel reports up and left as negative."""

BUTTONS = {BTN_SOUTH: "\r", BTN_EAST: " ", BTN_NORTH: "g", BTN_WEST: "1", BTN_SELECT: "x", BTN_MODE: "x"}
"""Button code -> the teleop key with the same meaning (:func:`bruce.cli.teleop.apply_key`)."""


@dataclass
class GamepadMapper:
    """Turns gamepad events into teleop actions.

    ``absinfo``: axis code -> (min, max) raw range of the device. ``limits``: user field -> (lo, hi) in SI units
    (from the ``user`` schema). ``deadzone``: fraction of the half-travel read as zero.
    """

    absinfo: Mapping[int, tuple[int, int]]
    limits: Mapping[str, tuple[float, float]]
    deadzone: float = 0.1
    _values: dict[str, float] = field(default_factory=dict)

    def axis(self, code: int, raw: int) -> tuple[str, float] | None:
        """The (field, value) an axis position requests, or None for an axis that is not mapped."""
        if code not in AXES or code not in self.absinfo:
            return None
        name, sign = AXES[code]
        lo_raw, hi_raw = self.absinfo[code]
        mid, half = (lo_raw + hi_raw) / 2.0, (hi_raw - lo_raw) / 2.0
        n = sign * (raw - mid) / half if half > 0 else 0.0
        n = max(-1.0, min(1.0, n))
        if abs(n) < self.deadzone:
            n = 0.0
        else:  # rescale so the value starts from zero at the deadzone's edge
            n = (abs(n) - self.deadzone) / (1.0 - self.deadzone) * (1.0 if n > 0 else -1.0)
        lo, hi = self.limits[name]
        return name, round(n * hi if n >= 0 else -n * lo, 4)

    def event(self, etype: int, code: int, value: int) -> dict[str, Any] | str | None:
        """One input event: a dict of field values (sticks), a teleop key (a button press), or None."""
        if etype == EV_ABS:
            got = self.axis(code, value)
            if got is None or self._values.get(got[0]) == got[1]:
                return None
            self._values[got[0]] = got[1]
            return {got[0]: got[1]}
        if etype == EV_KEY and value == 1 and code in BUTTONS:  # press (1), not release (0) or repeat (2)
            return BUTTONS[code]
        return None


def user_limits() -> dict[str, tuple[float, float]]:
    """The stick-controlled fields' limits from the ``user`` schema (the limits ``bruce shm set`` enforces)."""
    from bruce.shm.schemas import USER

    return {name: (float(USER.by_name[name].lo), float(USER.by_name[name].hi)) for name, _ in AXES.values()}


def open_gamepad(path: str | None) -> Any:
    """Open the evdev device ``path`` (default: the first device with a left stick and an A button).
    Raises UserError with one line when evdev is missing or no gamepad is found."""
    from bruce.errors import UserError

    try:
        import evdev
    except ImportError:
        raise UserError("--gamepad needs the evdev package: pip install -e \".[gamepad]\"") from None
    paths = [path] if path else evdev.list_devices()
    for p in paths:
        try:
            dev = evdev.InputDevice(p)
        except OSError as e:
            if path:
                raise UserError(f"--gamepad {path}: cannot open ({e.strerror})") from None
            continue
        caps = dev.capabilities()
        if ABS_X in [c if isinstance(c, int) else c[0] for c in caps.get(EV_ABS, [])] \
                and BTN_SOUTH in caps.get(EV_KEY, []):
            return dev
        if path:
            raise UserError(f"--gamepad {path}: {dev.name!r} has no left stick and A button")
        dev.close()
    raise UserError("--gamepad: no gamepad found among the input devices (is it connected? see /dev/input/)")


def mapper_for(dev: Any, deadzone: float = 0.1) -> GamepadMapper:
    """A :class:`GamepadMapper` with the axis ranges the device reports."""
    info = {}
    for item in dev.capabilities().get(EV_ABS, []):
        if isinstance(item, tuple):
            code, ai = item
            info[int(code)] = (int(ai.min), int(ai.max))
    return GamepadMapper(info, user_limits(), deadzone)
