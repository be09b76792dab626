"""Terrain for the simulator, as MJCF fragments inserted in the world body.

Each function returns ``(worldbody_xml, actuator_xml)``; only the seesaw has an actuator (a position servo on its
hinge, driven by the scenario to tilt it).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from bruce.errors import UserError

TERRAINS = ("flat", "slats", "seesaw")


def slats_xml(p: dict[str, Any]) -> str:
    """Random boxes of fixed height across the walking direction (dissertation fig. 4.7a)."""
    rng = np.random.default_rng(int(p.get("seed", 1)))
    h = float(p["height"])
    x = float(p["start_x"])
    parts = []
    for i in range(int(p["count"])):
        length = rng.uniform(*p["length_range"])
        parts.append(f'<geom name="slat{i}" type="box" size="{length / 2:.5f} {p["width"] / 2:.5f} {h / 2:.5f}" '
                     f'pos="{x + length / 2:.5f} 0 {h / 2:.5f}" rgba="0.6 0.45 0.3 1" contype="0" conaffinity="1" friction="1.0 0.02 0.001"/>')
        x += length + rng.uniform(*p["gap_range"])
    return "\n".join(parts)


def seesaw_xml(p: dict[str, Any]) -> tuple[str, str]:
    """A board on a hinge about the world y axis under the robot, position-servoed by actuator ``seesaw``."""
    L, W, T, H = (float(p[k]) for k in ("length", "width", "thickness", "pivot_height"))
    body = (f'<body name="seesaw" pos="0 0 {H:.5f}"><joint name="seesaw" type="hinge" axis="0 1 0" '
            f'damping="5" armature="0.05"/>'
            f'<inertial pos="0 0 {T / 2:.5f}" mass="2" diaginertia="0.05 0.06 0.1"/>'
            f'<geom name="seesaw_board" type="box" size="{L / 2:.5f} {W / 2:.5f} {T / 2:.5f}" pos="0 0 {T / 2:.5f}" '
            f'rgba="0.5 0.4 0.3 1" contype="0" conaffinity="1" friction="1.0 0.02 0.001"/></body>')
    act = '<position name="seesaw" joint="seesaw" kp="400" kv="20"/>'
    return body, act


def terrain_xml(name: str, params: dict[str, Any]) -> tuple[str, str, float]:
    """``(worldbody_xml, actuator_xml, ground_height)`` for a terrain name (``ground_height``: top surface under the
    robot's start position)."""
    if name == "flat":
        return "", "", 0.0
    if name == "slats":
        return slats_xml(params["slats"]), "", 0.0
    if name == "seesaw":
        b, a = seesaw_xml(params["seesaw"])
        return b, a, float(params["seesaw"]["pivot_height"]) + float(params["seesaw"]["thickness"])
    raise UserError(f"unknown terrain {name!r} (choose from {', '.join(TERRAINS)})")
