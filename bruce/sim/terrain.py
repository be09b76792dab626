"""Terrain for the simulator, as MJCF fragments around the robot (parameters: ``[terrain.*]`` of config/sim.toml).

A terrain spec is ``NAME`` or ``NAME@SEED`` (the seed of the random terrains, ``--terrain-seed``; without it the
``seed`` of the terrain's table). :func:`terrain_model` returns a :class:`Terrain`: XML for the world body before the
robot (static geoms, mocap bodies), after it (free bodies: declared after the robot so the robot's free joint stays
first in ``qpos``/``qvel``, which the driver assumes), ``<asset>`` entries (height fields) and actuators.

``flat``: the floor. ``slats``: random 1 cm boxes across the path (dissertation fig. 4.7a). ``seesaw``: a tilting
board (chapter 2). Section 4.5.2's hardware terrains:

``rough``
    A height field: a smooth random surface (Gaussian-filtered white noise, correlation length ``correlation``)
    scaled so that its largest deviation from the nominal level is ``amplitude`` (1.5 cm): heights in
    ``level +- amplitude`` above the floor; flat at the level within ``flat_radius`` of the start (the robot starts
    standing), blending into the random surface over ``blend``.
``soft``
    A compliant mat (a yoga mat's role) of ``thickness`` on the floor with its own contact softness (``solref``,
    ``solimp``; the mat has contact priority over the feet, so its parameters are the contact's). Measured sink of
    BRUCE standing: :func:`standing_sink` (docs/locomotion.md).
``sliding``
    Loose boards (free bodies) on the floor across the walking path; a board rests on a low-friction sheet
    (``floor_friction``) that only the boards touch, so a foot's push slides it while the foot grips the board
    (foot-board friction: the usual 1.0).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bruce.errors import UserError

TERRAINS = ("flat", "slats", "seesaw", "rough", "soft", "sliding")


@dataclass(frozen=True)
class Terrain:
    """MJCF fragments of one terrain (keyword arguments of :func:`bruce.model.mjcf.build_mjcf`, :meth:`mjcf_kwargs`)
    and ``ground_height`` [m]: the top surface under the robot's start position."""

    world: str = ""
    actuator: str = ""
    ground_height: float = 0.0
    asset: str = ""
    world_end: str = ""

    def mjcf_kwargs(self) -> dict[str, str]:
        return {"extra_world": self.world, "extra_actuator": self.actuator, "extra_asset": self.asset,
                "extra_world_end": self.world_end}


def parse_spec(spec: str) -> tuple[str, int | None]:
    """``NAME[@SEED]`` -> ``(name, seed or None)``; :class:`UserError` for an unknown name or a bad seed."""
    name, sep, seed = spec.partition("@")
    if name not in TERRAINS:
        raise UserError(f"unknown terrain {name!r} (choose from {', '.join(TERRAINS)})")
    if not sep:
        return name, None
    try:
        return name, int(seed)
    except ValueError:
        raise UserError(f"terrain {spec!r}: the seed after '@' must be an integer") from None


def with_seed(name: str, seed: int | None) -> str:
    """The spec of terrain ``name`` with ``seed`` (``--terrain-seed``; None: the configured seed)."""
    parse_spec(name)
    return name.partition("@")[0] if seed is None else f"{name.partition('@')[0]}@{int(seed)}"


def slat_boxes(p: dict[str, Any]) -> list[tuple[float, float, float, float]]:
    """The slats as ``(x_start, length, width, height)`` [m], world frame, centred on y = 0 (from ``p["seed"]``)."""
    rng = np.random.default_rng(int(p.get("seed", 1)))
    h = float(p["height"])
    x = float(p["start_x"])
    out = []
    for _ in range(int(p["count"])):
        length = rng.uniform(*p["length_range"])
        out.append((x, float(length), float(p["width"]), h))
        x += length + rng.uniform(*p["gap_range"])
    return out


def slats_xml(p: dict[str, Any]) -> str:
    """Random boxes of fixed height across the walking direction (dissertation fig. 4.7a)."""
    return "\n".join(
        f'<geom name="slat{i}" type="box" size="{length / 2:.5f} {w / 2:.5f} {h / 2:.5f}" '
        f'pos="{x + length / 2:.5f} 0 {h / 2:.5f}" rgba="0.6 0.45 0.3 1" contype="0" conaffinity="1" '
        'friction="1.0 0.02 0.001"/>' for i, (x, length, w, h) in enumerate(slat_boxes(p)))


def slats_of(spec: str, params: dict[str, Any]) -> list[tuple[float, float, float, float]]:
    """:func:`slat_boxes` of a terrain spec ``NAME[@SEED]`` (empty unless the terrain is ``slats``)."""
    name, seed = parse_spec(spec)
    if name != "slats":
        return []
    p = params.get(name, {})
    return slat_boxes(dict(p, seed=int(p.get("seed", 1)) if seed is None else seed))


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


def rough_heights(p: dict[str, Any], seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x, y, h)``: the rough terrain's grid (x: columns, y: rows [m], world) and heights ``h[row, col]`` [m]
    relative to the nominal level, ``max |h| = amplitude`` (exactly, unless the whole field is in the flat start)."""
    dx = float(p["spacing"])
    x = np.arange(float(p["x_range"][0]), float(p["x_range"][1]) + 0.5 * dx, dx)
    y = np.arange(float(p["y_range"][0]), float(p["y_range"][1]) + 0.5 * dx, dx)
    rng = np.random.default_rng(seed)
    w = rng.standard_normal((len(y), len(x)))
    sigma = float(p["correlation"]) / dx                     # Gaussian filter in cells, separable, wrap-free
    r = int(np.ceil(3 * sigma))
    k = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    k /= k.sum()
    w = np.apply_along_axis(lambda v: np.convolve(v, k, mode="same"), 1, w)
    w = np.apply_along_axis(lambda v: np.convolve(v, k, mode="same"), 0, w)
    X, Y = np.meshgrid(x, y)
    d = np.hypot(X, Y)
    r0, b = float(p["flat_radius"]), float(p["blend"])
    s = np.clip((d - r0) / b, 0.0, 1.0)
    w *= s * s * (3.0 - 2.0 * s)                             # flat start, smooth transition
    m = np.abs(w).max()
    h = w * (float(p["amplitude"]) / m) if m > 0 else w
    return x, y, h


def rough_xml(p: dict[str, Any], seed: int) -> tuple[str, str, float]:
    """``(asset, world, level)`` of the rough terrain: a MuJoCo height field over the grid of :func:`rough_heights`.

    MuJoCo scales the elevation data to ``[0, size_z]`` from its minimum to its maximum, so the geom sits at
    ``level + min(h)`` and ``size_z = max(h) - min(h)``: the surface is then exactly ``level + h`` (to the 6 digits
    written; tests/sim/test_terrain.py ray-casts it)."""
    x, y, h = rough_heights(p, seed)
    level = float(p["level"])
    lo, hi = float(h.min()), float(h.max())
    span = max(hi - lo, 1e-6)
    hx, hy = 0.5 * (x[-1] - x[0]), 0.5 * (y[-1] - y[0])
    elev = " ".join(f"{v:.6g}" for v in (h - lo)[::-1].ravel())   # MuJoCo's first row is the +y edge
    asset = (f'<hfield name="rough" nrow="{len(y)}" ncol="{len(x)}" size="{hx:.6g} {hy:.6g} {span:.6g} 0.01" '
             f'elevation="{elev}"/>')
    world = (f'<geom name="rough" type="hfield" hfield="rough" pos="{0.5 * (x[0] + x[-1]):.6g} '
             f'{0.5 * (y[0] + y[-1]):.6g} {level + lo:.6g}" rgba="0.55 0.6 0.5 1" contype="0" conaffinity="1" '
             f'condim="3" friction="1.0 0.02 0.001"/>')
    return asset, world, level


def soft_xml(p: dict[str, Any]) -> tuple[str, float]:
    """``(world, top)``: the compliant mat, a box of ``thickness`` on the floor with its own contact parameters."""
    t = float(p["thickness"])
    sx, sy = (float(v) for v in p["size"])
    world = (f'<geom name="mat" type="box" size="{sx / 2:.6g} {sy / 2:.6g} {t / 2:.6g}" pos="0 0 {t / 2:.6g}" '
             f'rgba="0.3 0.45 0.7 1" contype="0" conaffinity="1" condim="3" priority="1" '
             f'friction="1.0 0.02 0.001" solref="{p["solref"]}" solimp="{p["solimp"]}"/>')
    return world, t


def sliding_xml(p: dict[str, Any], seed: int) -> tuple[str, str]:
    """``(world, world_end)``: the low-friction sheet (touched by the boards only: contype/conaffinity bit 2) and the
    loose boards (free bodies), one after the other along x from ``start_x`` with random gaps in ``gap_range``."""
    rng = np.random.default_rng(seed)
    L, W, T, mass = (float(p[k]) for k in ("length", "width", "thickness", "mass"))
    mu = float(p["floor_friction"])
    sheet = (f'<geom name="slide_sheet" type="plane" size="5 5 0.1" contype="0" conaffinity="2" priority="2" '
             f'friction="{mu:.6g} 0.005 0.0001" rgba="0 0 0 0" group="3"/>')
    x = float(p["start_x"])
    boards = []
    # the model's compiler takes no inertia from geoms: a solid box's, explicitly
    inertia = " ".join(f"{mass * (a * a + b * b) / 12:.6g}" for a, b in ((W, T), (L, T), (L, W)))
    for i in range(int(p["count"])):
        boards.append(f'<body name="board{i}" pos="{x + L / 2:.6g} 0 {T / 2:.6g}"><freejoint name="board{i}"/>'
                      f'<inertial pos="0 0 0" mass="{mass:.6g}" diaginertia="{inertia}"/>'
                      f'<geom name="board{i}" type="box" size="{L / 2:.6g} {W / 2:.6g} {T / 2:.6g}" mass="0" '
                      f'contype="2" conaffinity="1" condim="3" friction="1.0 0.02 0.001" rgba="0.8 0.75 0.55 1"/>'
                      f'</body>')
        x += L + rng.uniform(*p["gap_range"])
    return sheet, "\n".join(boards)


def terrain_model(spec: str, params: dict[str, Any]) -> Terrain:
    """The :class:`Terrain` of a spec ``NAME[@SEED]`` with the ``[terrain]`` tables of config/sim.toml."""
    name, seed = parse_spec(spec)
    if name == "flat":
        return Terrain()
    p = params[name] if name in params else {}
    s = int(p.get("seed", 1)) if seed is None else seed
    if name == "slats":
        return Terrain(slats_xml(dict(p, seed=s)))
    if name == "seesaw":
        b, a = seesaw_xml(p)
        return Terrain(b, a, float(p["pivot_height"]) + float(p["thickness"]))
    if name == "rough":
        asset, world, level = rough_xml(p, s)
        return Terrain(world, "", level, asset=asset)
    if name == "soft":
        world, top = soft_xml(p)
        return Terrain(world, "", top)
    world, end = sliding_xml(p, s)
    return Terrain(world, "", 0.0, world_end=end)


def terrain_xml(name: str, params: dict[str, Any]) -> tuple[str, str, float]:
    """``(worldbody_xml, actuator_xml, ground_height)`` of the terrains that need nothing else (flat, slats, seesaw,
    soft); :func:`terrain_model` for every terrain."""
    t = terrain_model(name, params)
    if t.asset or t.world_end:
        raise UserError(f"terrain {name!r} needs terrain_model() (height field or free bodies)")
    return t.world, t.actuator, t.ground_height
