"""Gait kinds and ids: how the walking state machine uses a gait parameter set of ``config/gait.toml``.

Every gait set is a :class:`~bruce.control.dcm.params.GaitParams` table (timing, clearances, limits) plus an optional
``style`` sub-table read here into a :class:`GaitStyle` (sub-tables are ignored by the planner's parser):

``kind``
    ``"biped"``: alternating stance legs (walking, running, dancing); a flight phase follows each stance when
    ``T_f_max > 0``. ``"hop1"``: single-legged hopping, the leg ``hop_leg`` is always the stance leg and the other foot
    is held up beside it. ``"hop2"``: double-legged hopping, both feet in contact together, the midpoint of the feet is
    the CoP (dissertation 4.5.1); the feet keep ``feet_width`` apart.
``hold_height`` [m]
    hop1: the held foot's ankle above the stance ankle; ``hold_time`` [s] the time it takes to lift it there.
``liftoff_speed`` [m/s]
    Vertical CoM velocity asked for at the end of stance (the last ``push_time`` [s] of it) in gaits with a flight
    phase; 0 = the dissertation's constant CoM height reference in stance.
``liftoff_vfoot``
    The lifting foot's swing starts with this fraction of the planned lift-off CoM velocity (upward).
``flight_relative``
    hop1: the hop foot's flight path is planned relative to the estimated CoM instead of in the world frame (the
    estimated base position drifts in flight; see ``WalkingController._hop_flight_relative``).
``min_open_time`` [s]
    Hopping: the landing foot's switch must have been open this long in the flight before its closing counts as the
    touchdown (0: any opening; a scuff at lift-off then ended the flight after a few ms with the foot unmoved).
``stop_both_feet``
    hop1 stopping: the last flight lands on both feet (the held foot beside the hop foot, their midpoint on the
    planned foothold) instead of putting the held foot down after a one-legged landing (the CoM is then over the hop
    foot's edge and BRUCE tipped over it).
``calib_from_velocity``
    The velocity calibration measures the achieved velocity as the mean estimated CoM velocity over the cycle
    instead of the CoM displacement between touchdowns (hop1: the estimated base position jumps in every flight and
    at every landing, so the displacement read ~0.05 m/s forward while BRUCE hopped in place and the calibration
    cancelled the command).
``shift_fraction``, ``shift_time``
    CoM shift toward the first stance foot before the first lift-off (overrides ``[walking]``).

Gait ids (the ``gait`` byte of the ``user`` and ``plan`` segments): 0 = "the gait the stack was started with",
then :data:`GAIT_NAMES` in order.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Mapping

from bruce.control.dcm.params import load_gait_table, set_node
from bruce.enums import GAIT_NAMES, Gait, gait_id, gait_name  # noqa: F401 (this module's vocabulary)
from bruce.errors import ConfigError

KINDS = ("biped", "hop1", "hop2")


@dataclass(frozen=True)
class GaitStyle:
    """The ``style`` of a gait set (module docstring for each key). Every key but the two shifts is required: the
    walking set's style table lists them all, and a set's own table changes its base's (:func:`load_style`)."""

    kind: str
    hop_leg: str
    feet_width: float                  # m
    hold_height: float                 # m
    hold_time: float                   # s
    liftoff_speed: float               # m/s
    push_time: float                   # s
    liftoff_vfoot: float               # fraction of the planned lift-off CoM speed
    flight_relative: bool
    calib_from_velocity: bool
    min_open_time: float               # s
    stop_both_feet: bool
    shift_fraction: float | None = None   # None: absent from the file, config/walking.toml's shift applies
    shift_time: float | None = None       # s; None as shift_fraction


OPTIONAL_STYLE_KEYS = ("shift_fraction", "shift_time")
"""The style keys a gait file may leave out (the walking state machine's own shift applies)."""


def parse_style(d: Mapping[str, Any] | None, where: str = "") -> GaitStyle:
    """A :class:`GaitStyle` from a complete ``style`` table; :class:`ConfigError` (one line) on an unknown or a
    missing key or a bad value."""
    d = dict(d or {})
    known = set(GaitStyle.__dataclass_fields__)
    bad = sorted(set(d) - known)
    if bad:
        raise ConfigError(f"{where}.style: unknown keys {', '.join(bad)}")
    missing = [k for k in GaitStyle.__dataclass_fields__ if k not in d and k not in OPTIONAL_STYLE_KEYS]
    if missing:
        raise ConfigError(f"{where}.style: missing key '{missing[0]}' (the walking set's style lists every key)")
    s = GaitStyle(**d)
    if s.kind not in KINDS:
        raise ConfigError(f"{where}.style.kind must be one of {', '.join(KINDS)}, got {s.kind!r}")
    if s.hop_leg not in ("l", "r"):
        raise ConfigError(f"{where}.style.hop_leg must be 'l' or 'r', got {s.hop_leg!r}")
    if not (s.feet_width > 0 and s.hold_time > 0 and s.push_time > 0 and s.liftoff_speed >= 0):
        raise ConfigError(f"{where}.style: feet_width, hold_time, push_time must be > 0, liftoff_speed >= 0")
    return s


def style_table(table: Mapping[str, Any], set_name: str, depth: int = 0) -> dict[str, Any]:
    """The ``style`` of ``set_name`` in ``table``: its ``base`` set's style (recursively) changed by its own
    ``style`` sub-table, key by key (the gait parameters inherit whole keys the same way)."""
    if depth > 8:
        raise ConfigError(f"gait set '{set_name}': 'base' chain too deep")
    node = set_node(table, set_name)
    base = node.get("base")
    d = style_table(table, str(base), depth + 1) if base is not None else {}
    d.update(node.get("style") or {})
    return d


def load_style(set_name: str) -> GaitStyle:
    """The style of gait set ``set_name`` (e.g. ``"bruce.hop1"``): :func:`style_table`, checked."""
    return parse_style(style_table(load_gait_table(), set_name), set_name)
