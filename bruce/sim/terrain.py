"""Terrain for the simulator, as MJCF fragments inserted in the world body.

Each function returns ``(worldbody_xml, actuator_xml)``; no terrain has an actuator (the seesaw board is a mocap
body whose pitch the scenario prescribes).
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
    """A board tilting about the world y axis under the robot, its pivot ``pivot_height`` above the floor.

    The board is a MuJoCo mocap body (prescribed motion, no joint, no actuator): the scenario sets its pitch every
    control tick (:func:`bruce.threads.sim_driver.seesaw_profile`, ``data.mocap_quat[0]``). A hinged, servoed board
    declared before the robot would shift every robot index of ``qpos``/``qvel`` (the driver assumes the robot's free
    joint first), which is what made the first version blow up within 0.3 s."""
    L, W, T, H = (float(p[k]) for k in ("length", "width", "thickness", "pivot_height"))
    body = (f'<body name="seesaw" mocap="true" pos="0 0 {H:.5f}">'
            f'<geom name="seesaw_board" type="box" size="{L / 2:.5f} {W / 2:.5f} {T / 2:.5f}" pos="0 0 {T / 2:.5f}" '
            f'rgba="0.5 0.4 0.3 1" contype="0" conaffinity="1" friction="1.0 0.02 0.001"/></body>')
    return body, ""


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
