"""Gait parameter sets for the DCM planner (``config/gait.toml``), validated into an immutable :class:`GaitParams`.

Units SI; every length/limit is in the robot (heading) frame: x forward, y left. See the header of
``config/gait.toml`` for the meaning and sign conventions of each key (dissertation chapter 3).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, fields
from typing import Any, Mapping

from bruce import GRAVITY
from bruce.config import load_toml
from bruce.errors import ConfigError

G = GRAVITY
"""Gravitational acceleration [m/s^2] (dissertation eq. 3.1): :data:`bruce.GRAVITY`."""


@dataclass(frozen=True)
class GaitParams:
    """One gait parameter set. Limits are ``(min, max)`` tuples; weights are per heading-frame axis ``(x, y)``."""

    com_height: float
    T_s: float
    T_s_min: float
    T_s_max: float
    T_f: float
    T_f_min: float
    T_f_max: float
    T_g: float
    d_y: float
    d_x: float
    L_x: tuple[float, float]
    L_y_left: tuple[float, float]
    L_y_right: tuple[float, float]
    W_L: tuple[float, float]
    W_b: tuple[float, float]
    w_s: float
    w_f: float
    b_offset: tuple[float, float]
    preview: int
    swing_apex: float
    swing_t_apex: float
    swing_z_land: float
    swing_descent_speed: float
    mass: float = 1.0
    name: str = ""

    @property
    def omega(self) -> float:
        """Natural frequency of the LIP, ``sqrt(g / com_height)`` [1/s] (eq. 3.14)."""
        return math.sqrt(G / self.com_height)

    def L_y(self, leg: str) -> tuple[float, float]:
        """Lateral step limits from a stance foot ``leg`` (``"l"`` or ``"r"``)."""
        return self.L_y_left if leg == "l" else self.L_y_right

    def with_overrides(self, **kw: Any) -> "GaitParams":
        """A validated copy with some fields replaced (``None`` values are ignored)."""
        kw = {k: v for k, v in kw.items() if v is not None}
        if not kw:
            return self
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d.update(kw)
        return parse_gait(d, self.name)


_PAIRS = ("L_x", "L_y_left", "L_y_right", "W_L", "W_b", "b_offset")


def _num(d: Mapping[str, Any], k: str, where: str) -> float:
    try:
        v = float(d[k])
    except KeyError:
        raise ConfigError(f"{where}: missing key '{k}'") from None
    except (TypeError, ValueError):
        raise ConfigError(f"{where}.{k}: not a number: {d[k]!r}") from None
    if not math.isfinite(v):
        raise ConfigError(f"{where}.{k}: must be finite, got {v}")
    return v


def _pair(d: Mapping[str, Any], k: str, where: str) -> tuple[float, float]:
    try:
        v = d[k]
        a, b = (float(x) for x in v)
    except KeyError:
        raise ConfigError(f"{where}: missing key '{k}'") from None
    except (TypeError, ValueError):
        raise ConfigError(f"{where}.{k}: expected two numbers, got {d[k]!r}") from None
    if not (math.isfinite(a) and math.isfinite(b)):
        raise ConfigError(f"{where}.{k}: must be finite, got {d[k]!r}")
    return (a, b)


GAIT_SUBTABLES = ("style", "experiment")
"""Sub-tables a gait set may hold: its gait style (:func:`bruce.control.gaits.parse_style`) and the reduced-order
push experiment (:func:`experiment_table`)."""


def parse_gait(d: Mapping[str, Any], name: str = "", source: str = "") -> GaitParams:
    """Validate a mapping of gait keys (sub-tables are ignored) into :class:`GaitParams`.

    Raises :class:`~bruce.errors.ConfigError` (a ``UserError``: one line, exit 2 in the CLI) on a missing, unknown or
    out-of-range value: non-positive height or durations, a min above its max, a nominal outside its limits.
    """
    where = f"gait '{name}'" if name else "gait"
    if source:      # the file too (#19: a typo names the file and the key)
        where = f"{source} [{name}]" if name else source
    known = {f.name for f in fields(GaitParams)}
    unknown = sorted(k for k, v in d.items() if k not in known and k != "base"
                     and not (isinstance(v, Mapping) and k in GAIT_SUBTABLES))
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {', '.join(unknown)}")
    kw: dict[str, Any] = {}
    for f in fields(GaitParams):
        if f.name == "name":
            continue
        if f.name in _PAIRS:
            kw[f.name] = _pair(d, f.name, where)
        elif f.name == "preview":
            p = _num(d, "preview", where)
            if p != int(p) or p < 1:
                raise ConfigError(f"{where}.preview: must be an integer >= 1, got {d['preview']!r}")
            kw["preview"] = int(p)
        elif f.name == "mass" and "mass" not in d:
            kw["mass"] = 1.0
        else:
            kw[f.name] = _num(d, f.name, where)
    g = GaitParams(name=name, **kw)
    _validate(g, where)
    return g


def _validate(g: GaitParams, where: str) -> None:
    def req(cond: bool, msg: str) -> None:
        if not cond:
            raise ConfigError(f"{where}: {msg}")

    req(g.com_height > 0, f"com_height must be > 0, got {g.com_height}")
    req(g.mass > 0, f"mass must be > 0, got {g.mass}")
    req(g.T_s_min > 0, f"T_s_min must be > 0, got {g.T_s_min}")
    req(g.T_s_min <= g.T_s_max, f"T_s_min {g.T_s_min} > T_s_max {g.T_s_max}")
    req(g.T_s > 0, f"T_s must be > 0, got {g.T_s}")
    req(g.T_s_min <= g.T_s <= g.T_s_max, f"T_s {g.T_s} outside [T_s_min, T_s_max] = [{g.T_s_min}, {g.T_s_max}]")
    req(g.T_f_min >= 0, f"T_f_min must be >= 0, got {g.T_f_min}")
    req(g.T_f_min <= g.T_f_max, f"T_f_min {g.T_f_min} > T_f_max {g.T_f_max}")
    req(g.T_f >= 0, f"T_f must be >= 0, got {g.T_f}")
    req(g.T_f_min <= g.T_f <= g.T_f_max, f"T_f {g.T_f} outside [T_f_min, T_f_max] = [{g.T_f_min}, {g.T_f_max}]")
    req(g.T_g >= 0, f"T_g must be >= 0, got {g.T_g}")
    for k in ("L_x", "L_y_left", "L_y_right"):
        lo, hi = getattr(g, k)
        req(lo <= hi, f"{k}: min {lo} > max {hi}")
    for k in ("W_L", "W_b"):
        req(min(getattr(g, k)) > 0, f"{k}: weights must be > 0, got {list(getattr(g, k))}")
    req(g.w_s >= 0 and g.w_f >= 0, f"w_s, w_f must be >= 0, got {g.w_s}, {g.w_f}")
    req(g.swing_t_apex > 0, f"swing_t_apex must be > 0, got {g.swing_t_apex}")
    req(g.swing_descent_speed >= 0, f"swing_descent_speed must be >= 0, got {g.swing_descent_speed}")


def load_gait_table(path: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The parsed gait TOML (``config/gait.toml`` by default, or the given file)."""
    return load_toml(path if path is not None else "gait")


def load_gait(set_name: str = "bruce.walk", path: str | os.PathLike[str] | None = None,
              **overrides: Any) -> GaitParams:
    """Load the parameter set ``set_name`` (dotted, e.g. ``"bruce.walk"`` or ``"rom"``), then apply ``overrides``.

    A set may name another set in ``base`` whose keys it inherits.
    """
    table = load_gait_table(path)
    set_name = set_name_in(table, set_name)
    d = resolve_set(table, set_name, depth=0)
    g = parse_gait(d, set_name, source=os.path.basename(path) if path is not None else "gait.toml")
    return g.with_overrides(**overrides)


def set_name_in(table: Mapping[str, Any], set_name: str) -> str:
    """The set ``set_name`` names in ``table``: itself, or ``bruce.<name>`` when the file has no set of that name, so
    that every command spells BRUCE's gaits alike (``--gait walk`` as ``bruce sim`` takes it, or ``bruce.walk``)."""
    names = gait_set_names(table)
    if set_name not in names and f"bruce.{set_name}" in names:
        return f"bruce.{set_name}"
    return set_name


def _lookup(table: Mapping[str, Any], set_name: str) -> Mapping[str, Any]:
    node: Any = table
    for part in set_name.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise ConfigError(f"gait set '{set_name}' not found (have: {', '.join(gait_set_names(table))})")
        node = node[part]
    if not isinstance(node, Mapping):
        raise ConfigError(f"gait set '{set_name}' is not a table")
    return node


def set_node(table: Mapping[str, Any], set_name: str) -> Mapping[str, Any]:
    """The table of set ``set_name`` itself (its own keys, ``base`` not followed; :func:`set_name_in` spelling)."""
    return _lookup(table, set_name_in(table, set_name))


def resolve_set(table: Mapping[str, Any], set_name: str, depth: int) -> dict[str, Any]:
    if depth > 8:
        raise ConfigError(f"gait set '{set_name}': 'base' chain too deep")
    node = dict(_lookup(table, set_name_in(table, set_name)))
    base = node.pop("base", None)
    if base is None:
        return node
    d = resolve_set(table, str(base), depth + 1)
    d.update(node)
    return d


def gait_set_names(table: Mapping[str, Any], prefix: str = "") -> list[str]:
    """Dotted names of every table holding a ``T_s`` key (a gait set)."""
    out = []
    for k, v in table.items():
        if isinstance(v, Mapping):
            name = f"{prefix}{k}"
            if "T_s" in v or "base" in v:
                out.append(name)
            out.extend(gait_set_names(v, name + "."))
    return out


def experiment_table(set_name: str = "rom", path: str | os.PathLike[str] | None = None) -> dict[str, Any]:
    """The ``[<set>.experiment]`` table of the reduced-order push test (empty if absent)."""
    table = load_gait_table(path)
    node = _lookup(table, set_name)
    exp = node.get("experiment", {})
    return dict(exp) if isinstance(exp, Mapping) else {}


__all__ = ["G", "GaitParams", "parse_gait", "resolve_set", "load_gait", "load_gait_table", "gait_set_names", "experiment_table"]
