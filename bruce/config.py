"""Loading the TOML configuration in ``config/`` into typed, immutable objects.

``config/robot.toml`` is the single source of truth for the robot's parameters. This module only parses and
validates; it derives nothing. The directory is found, in order, from the ``BRUCE_CONFIG_DIR`` environment
variable, or ``config/`` next to the package (the repository checkout installed with ``pip install -e``).
"""

from __future__ import annotations

import dataclasses
import math
import os
import tomllib
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Collection, TypeVar

import numpy as np

from bruce.enums import LEGS
from bruce.errors import ConfigError

T = TypeVar("T")

"""Leg suffixes, right first (see the package docstring)."""

LINK_NAMES = ("hip_yaw", "hip_roll", "hip_pitch", "knee", "ankle")
"""Per-leg link names; link i is moved by DH joint theta_i."""


def config_dir() -> Path:
    """The configuration directory (``$BRUCE_CONFIG_DIR`` or the repository's ``config/``)."""
    env = os.environ.get("BRUCE_CONFIG_DIR")
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[1] / "config"


def load_toml(name_or_path: str | os.PathLike[str]) -> dict[str, Any]:
    """Parse a TOML file; ``name_or_path`` is a path or a bare name looked up in :func:`config_dir`."""
    p = Path(name_or_path)
    if not p.suffix:
        p = p.with_suffix(".toml")
    if not p.exists() and not p.is_absolute():
        p = config_dir() / p.name
    try:
        with open(p, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"config file not found: {p}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"cannot parse {p}: {e}") from None


@dataclass(frozen=True)
class LinkInertia:
    """Mass properties of one rigid body in its own (DH link) frame.

    ``com`` [m] is the centre of mass in the link frame; ``inertia`` [kg m^2] is the 3x3 inertia tensor about the COM,
    axes of the link frame.
    """

    mass: float
    com: np.ndarray
    inertia: np.ndarray


@dataclass(frozen=True)
class Kinematics:
    """Leg geometry constants of dissertation eqs. 2.8-2.25 [m]. ``hy`` is the magnitude (right leg is -hy)."""

    hx: float
    hy: float
    hz: float
    d2: float
    a3: float
    a4: float
    a5: float
    a_toe: float
    a_heel: float

    def hy_leg(self, leg: str) -> float:
        """Signed lateral hip offset: -hy for the right leg, +hy for the left."""
        return -self.hy if leg == "r" else self.hy

    def as_array(self) -> np.ndarray:
        """``[hx, hy, hz, d2, a3, a4, a5, a_toe, a_heel]`` as float64 (the order numba kernels expect)."""
        return np.array([self.hx, self.hy, self.hz, self.d2, self.a3, self.a4, self.a5, self.a_toe, self.a_heel])


@dataclass(frozen=True)
class Foot:
    width: float
    contact_radius: float
    toe_switch_N: float
    heel_switch_N: float


@dataclass(frozen=True)
class Actuators:
    ids_right: tuple[int, ...]
    ids_left: tuple[int, ...]
    torque_constant: float
    iq_max: float
    iq_clamp: float
    torque_max: float
    reduction: float
    reflected_inertia: float
    motor_lower: np.ndarray
    motor_upper: np.ndarray
    joint_armature: np.ndarray
    """Joint-space reflected rotor inertia per leg joint [kg m^2] (same for both legs)."""


@dataclass(frozen=True)
class JointLimits:
    """DH joint limits [rad] per joint of one leg, plus the knee-dependent ankle table (dissertation Table 2.3,
    physical convention in degrees as stored in the file)."""

    lower: np.ndarray
    upper: np.ndarray
    straight: np.ndarray
    stand: np.ndarray
    ankle_knee_deg: np.ndarray
    ankle_min_deg: np.ndarray
    ankle_max_deg: np.ndarray


@dataclass(frozen=True)
class RobotConfig:
    """Everything in ``config/robot.toml``."""

    name: str
    kin: Kinematics
    foot: Foot
    joints: JointLimits
    actuators: Actuators
    body: LinkInertia
    links: dict[str, LinkInertia]  # keys like "hip_pitch_r"
    imu_position: np.ndarray
    geometry: dict[str, Any] = field(default_factory=dict)
    source: str = ""
    arms: dict[str, Any] = field(default_factory=dict)
    """The ``[arms]`` table as read; parsed and validated by :func:`bruce.model.arms.load_arms` (issue 25)."""

    @property
    def mass_total(self) -> float:
        """Total mass [kg] of the modelled bodies."""
        return self.body.mass + sum(li.mass for li in self.links.values())

    def link(self, name: str, leg: str) -> LinkInertia:
        return self.links[f"{name}_{leg}"]


_REQUIRED = object()


def check_keys(d: Any, allowed: Collection[str], where: str) -> dict[str, Any]:
    """``d`` if it is a table whose keys are all in ``allowed``; else ConfigError naming the first unknown key (a
    typo such as ``positon`` must never leave a parameter at its default silently)."""
    if not isinstance(d, dict):
        raise ConfigError(f"{where}: expected a table, got {d!r}"[:160])
    extra = sorted(set(d) - set(allowed))
    if extra:
        raise ConfigError(f"{where}: unknown key '{extra[0]}' (known: {', '.join(sorted(allowed))})")
    return d


def require_keys(d: Any, keys: tuple[str, ...], where: str) -> dict[str, Any]:
    """``d`` if it is a table with exactly ``keys``: an unknown key or a missing one is a ConfigError naming it (the
    file is then the one source of every value: no code default is there to fall back on)."""
    d = check_keys(d, keys, where)
    missing = [k for k in keys if k not in d]
    if missing:
        raise ConfigError(f"{where}: missing key '{missing[0]}'")
    return d


def number(d: dict[str, Any], key: str, where: str, *, lo: float | None = None, hi: float | None = None,
           lo_open: bool = False, integer: bool = False, unit: str = "", default: Any = _REQUIRED) -> Any:
    """``d[key]`` checked: a number (not a string, not a bool), finite, an integer if ``integer``, within
    ``[lo, hi]`` (``(lo, hi]`` if ``lo_open``). ConfigError names ``where.key``, the rule and the value, one line."""
    if key not in d:
        if default is _REQUIRED:
            raise ConfigError(f"{where}: missing key '{key}'")
        return default
    v = d[key]
    label = f"{where}.{key}"
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ConfigError(f"{label}: must be {'an integer' if integer else 'a number'}, got {v!r}"[:160])
    if integer and not isinstance(v, int):
        raise ConfigError(f"{label}: must be an integer, got {v!r}")
    if not math.isfinite(v):
        raise ConfigError(f"{label}: must be finite, got {v!r}")
    bad = (lo is not None and (v <= lo if lo_open else v < lo)) or (hi is not None and v > hi)
    if bad:
        lo_t = "-inf" if lo is None else f"{lo:g}"
        hi_t = "inf" if hi is None else f"{hi:g}"
        rng = f"{'(' if lo_open or lo is None else '['}{lo_t}, {hi_t}{']' if hi is not None else ')'}"
        raise ConfigError(f"{label}: {v!r}{' ' + unit if unit else ''} is out of range {rng}")
    return v


def dataclass_from_table(cls: type[T], d: Any, where: str, ranges: dict[str, tuple[float, float]],
                         optional: tuple[str, ...] = ()) -> T:
    """The frozen dataclass ``cls`` from TOML table ``d``, every field required but those in ``optional``: unknown
    and missing keys refused, ``bool`` fields true/false, every other field a finite number in its ``ranges`` entry
    (``int`` fields integers). One ConfigError line naming ``where.key`` (the file is the one source of the values:
    the class has no defaults to fall back on)."""
    names = [f.name for f in dataclasses.fields(cls)]   # type: ignore[arg-type]
    d = check_keys(d, names, where)
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):   # type: ignore[arg-type]
        if f.name not in d:
            if f.name in optional:
                continue
            raise ConfigError(f"{where}: missing key '{f.name}'")
        if str(f.type) == "bool":
            if not isinstance(d[f.name], bool):
                raise ConfigError(f"{where}.{f.name}: must be true or false, got {d[f.name]!r}")
            out[f.name] = d[f.name]
        else:
            lo, hi = ranges[f.name]
            out[f.name] = number(d, f.name, where, lo=lo, hi=hi, integer=str(f.type) == "int")
    return cls(**out)


def _vec(d: dict[str, Any], key: str, n: int, where: str) -> np.ndarray:
    try:
        raw = d[key]
        if isinstance(raw, str) or (isinstance(raw, list) and any(isinstance(x, (str, bool)) for x in raw)):
            raise ValueError(raw)
        v = np.asarray(raw, dtype=float)
    except KeyError:
        raise ConfigError(f"{where}: missing key '{key}'") from None
    except (TypeError, ValueError):
        raise ConfigError(f"{where}.{key}: expected {n} finite numbers, got {d[key]!r}"[:160]) from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{where}.{key}: expected {n} finite numbers, got {d[key]!r}")
    return v


MAX_BODY_MASS = 10.0    # kg: a bound per rigid body of a 4.5 kg robot (catches 1e300 or a unit slip, not tuning)
MAX_LENGTH = 2.0        # m: a bound for geometry constants and centre-of-mass offsets
MAX_INERTIA = 1.0       # kg m^2: a bound per inertia entry


def _inertia(d: dict[str, Any], where: str) -> LinkInertia:
    check_keys(d, ("mass", "com", "inertia"), where)
    m = float(number(d, "mass", where, lo=0.0, hi=MAX_BODY_MASS, unit="kg"))
    com = _vec(d, "com", 3, where)
    if np.any(np.abs(com) > MAX_LENGTH):
        raise ConfigError(f"{where}.com: beyond {MAX_LENGTH} m from the link frame: {com.tolist()}")
    ixx, iyy, izz, ixy, ixz, iyz = _vec(d, "inertia", 6, where)
    if max(abs(ixx), abs(iyy), abs(izz), abs(ixy), abs(ixz), abs(iyz)) > MAX_INERTIA:
        raise ConfigError(f"{where}.inertia: an entry beyond {MAX_INERTIA} kg m^2")
    I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    if m > 0 and np.min(np.linalg.eigvalsh(I)) <= 0:
        raise ConfigError(f"{where}.inertia: not positive definite")
    return LinkInertia(m, com, I)


def _float(d: dict[str, Any], key: str, where: str, positive: bool = False) -> float:
    try:
        v = float(d[key])
    except KeyError:
        raise ConfigError(f"{where}: missing key '{key}'") from None
    except (TypeError, ValueError):
        raise ConfigError(f"{where}.{key}: not a number: {d[key]!r}") from None
    if not np.isfinite(v) or (positive and v <= 0):
        raise ConfigError(f"{where}.{key}: must be {'> 0' if positive else 'finite'}, got {v}")
    return v


def parse_robot(d: dict[str, Any], source: str = "") -> RobotConfig:
    """Validate a parsed ``robot.toml`` dictionary (every table's keys checked: unknown keys are errors)."""
    where = source or "robot.toml"
    check_keys(d, ("name", "kinematics", "foot", "joints", "actuators", "links", "imu", "geometry", "arms"), where)
    try:
        check_keys(d["kinematics"], ("hx", "hy", "hz", "d2", "a3", "a4", "a5", "a_toe", "a_heel", "design_a3",
                                     "design_a4"), "kinematics")
        check_keys(d["foot"], ("width", "contact_radius", "toe_switch_N", "heel_switch_N"), "foot")
        check_keys(d["joints"], ("names", "lower", "upper", "straight", "stand", "ankle_range"), "joints")
        check_keys(d["joints"]["ankle_range"], ("knee_deg", "ankle_min_deg", "ankle_max_deg"), "joints.ankle_range")
        check_keys(d["actuators"], ("ids_right", "ids_left", "torque_constant", "iq_max", "iq_clamp", "torque_max",
                                    "reduction", "reflected_inertia", "motor_lower", "motor_upper", "joint_armature"),
                   "actuators")
        check_keys(d["links"], ("body", *(f"{n}_{leg}" for n in LINK_NAMES for leg in LEGS)), "links")
        check_keys(d.get("imu", {}), ("position",), "imu")
        check_keys(d.get("geometry", {}), ("torso_box_half", "torso_box_center", "limb_radius"), "geometry")
        if not isinstance(d.get("name", "bruce"), str):
            raise ConfigError(f"{where}: name must be a string, got {d['name']!r}")
        for f_ in ("hx", "hy", "hz", "d2", "a3", "a4", "a5", "a_toe", "a_heel"):
            number(d["kinematics"], f_, "kinematics", lo=-MAX_LENGTH, hi=MAX_LENGTH, unit="m")
        k = d["kinematics"]
        kin = Kinematics(**{f: _float(k, f, "kinematics", positive=f not in ("d2",)) for f in
                            ("hx", "hy", "hz", "d2", "a3", "a4", "a5", "a_toe", "a_heel")})
        f = d["foot"]
        foot = Foot(*(_float(f, x, "foot", positive=True) for x in ("width", "contact_radius", "toe_switch_N",
                                                                     "heel_switch_N")))
        j = d["joints"]
        ar = j["ankle_range"]
        na = len(ar["knee_deg"])
        joints = JointLimits(
            _vec(j, "lower", 5, "joints"), _vec(j, "upper", 5, "joints"), _vec(j, "straight", 5, "joints"),
            _vec(j, "stand", 5, "joints"), _vec(ar, "knee_deg", na, "joints.ankle_range"),
            _vec(ar, "ankle_min_deg", na, "joints.ankle_range"), _vec(ar, "ankle_max_deg", na, "joints.ankle_range"))
        if np.any(joints.lower >= joints.upper):
            raise ConfigError("joints: every lower limit must be below its upper limit")
        a = d["actuators"]
        act = Actuators(tuple(int(x) for x in a["ids_right"]), tuple(int(x) for x in a["ids_left"]),
                        _float(a, "torque_constant", "actuators", True), _float(a, "iq_max", "actuators", True),
                        _float(a, "iq_clamp", "actuators", True), _float(a, "torque_max", "actuators", True),
                        _float(a, "reduction", "actuators", True), _float(a, "reflected_inertia", "actuators"),
                        _vec(a, "motor_lower", 5, "actuators"), _vec(a, "motor_upper", 5, "actuators"),
                        _vec(a, "joint_armature", 5, "actuators"))
        links_d = d["links"]
        body = _inertia(links_d["body"], "links.body")
        links = {}
        for leg in LEGS:
            for n in LINK_NAMES:
                key = f"{n}_{leg}"
                links[key] = _inertia(links_d[key], f"links.{key}")
        imu = _vec(d.get("imu", {"position": [0, 0, 0]}), "position", 3, "imu")
    except KeyError as e:
        raise ConfigError(f"{source or 'robot config'}: missing section or key {e}") from None
    return RobotConfig(str(d.get("name", "bruce")), kin, foot, joints, act, body, links, imu,
                       dict(d.get("geometry", {})), source, dict(d.get("arms", {})))


@lru_cache(maxsize=8)
def _load_robot_cached(path: str) -> RobotConfig:
    return parse_robot(load_toml(path), source=path)


def load_robot(path: str | os.PathLike[str] | None = None) -> RobotConfig:
    """Load and validate ``config/robot.toml`` (or the given file). Cached per path; the result is immutable."""
    p = Path(path) if path is not None else config_dir() / "robot.toml"
    return _load_robot_cached(str(p.resolve()))


@dataclass(frozen=True)
class RuntimeConfig:
    """``config/runtime.toml``: scheduling of the stack's processes and the overload / fall rules.

    ``priority``: SCHED_FIFO priority (1..99) per process name; ``cpus``: allowed CPUs per process name;
    ``late_factor`` [1], ``window``/``late_ticks``/``stall_ticks`` [ticks]: the overrun rule; ``tilt_deg`` [deg],
    ``com_height_fraction`` [1], ``confirm_ticks`` [ticks]: the fall rule.
    """

    policy: str
    mlockall: bool
    gc_freeze: bool
    priority: dict[str, int]
    cpus: dict[str, tuple[int, ...]]
    late_factor: float
    window: int
    late_ticks: int
    stall_ticks: int
    tilt_deg: float
    com_height_fraction: float
    confirm_ticks: int
    state_rate_hz: int                # [rates] state_hz: estimation and the high level [Hz]
    wbc_rates_hz: tuple[int, ...]     # [rates] wbc_hz: the low level's rates --wbc-rate accepts [Hz]
    fast_cpus: dict[str, tuple[int, ...]]   # [rates.cpus]: [scheduling.cpus] entries replaced above state_hz


def _keys(d: dict[str, Any], allowed: tuple[str, ...], where: str) -> None:
    extra = sorted(set(d) - set(allowed))
    if extra:
        raise ConfigError(f"{where}: unknown key '{extra[0]}' (known: {', '.join(allowed)})")


def _int(d: dict[str, Any], key: str, where: str, lo: int, hi: int) -> int:
    v = d.get(key)
    if not isinstance(v, int) or isinstance(v, bool) or not lo <= v <= hi:
        raise ConfigError(f"{where}.{key}: must be an integer in [{lo}, {hi}], got {v!r}")
    return v


def parse_runtime(d: dict[str, Any], source: str = "runtime.toml") -> RuntimeConfig:
    """Validate a parsed ``runtime.toml`` (every key typed and range-checked, unknown keys refused)."""
    _keys(d, ("scheduling", "overrun", "fall", "rates"), source)
    s, o, f = d.get("scheduling", {}), d.get("overrun", {}), d.get("fall", {})
    r = d.get("rates", {})
    _keys(r, ("state_hz", "wbc_hz", "cpus"), f"{source} rates")
    state_hz = _int(r, "state_hz", f"{source} rates", 1, 10_000)
    wbc = r.get("wbc_hz")
    if not isinstance(wbc, list) or not wbc or not all(isinstance(x, int) and not isinstance(x, bool)
                                                       and x > 0 and x % state_hz == 0 for x in wbc):
        raise ConfigError(f"{source} rates.wbc_hz: must be a non-empty list of multiples of state_hz, got {wbc!r}")
    _keys(s, ("policy", "mlockall", "gc_freeze", "priority", "cpus"), f"{source} scheduling")
    _keys(o, ("late_factor", "window", "late_ticks", "stall_ticks"), f"{source} overrun")
    _keys(f, ("tilt_deg", "com_height_fraction", "confirm_ticks"), f"{source} fall")
    if s.get("policy") not in ("fifo", "other"):
        raise ConfigError(f"{source} scheduling.policy: must be \"fifo\" or \"other\", got {s.get('policy')!r}")
    for k in ("mlockall", "gc_freeze"):
        if not isinstance(s.get(k), bool):
            raise ConfigError(f"{source} scheduling.{k}: must be true or false, got {s.get(k)!r}")
    prio = {n: _int(s["priority"], n, f"{source} scheduling.priority", 1, 99) for n in s.get("priority", {})}
    cpus: dict[str, tuple[int, ...]] = {}
    fast_cpus: dict[str, tuple[int, ...]] = {}
    for where, table, out in (("scheduling.cpus", s.get("cpus", {}), cpus), ("rates.cpus", r.get("cpus", {}),
                                                                               fast_cpus)):
        for n, v in table.items():
            if not isinstance(v, list) or not v or not all(isinstance(c, int) and 0 <= c < 1024 for c in v):
                raise ConfigError(f"{source} {where}.{n}: must be a non-empty list of CPU numbers, got {v!r}")
            out[n] = tuple(v)
    window = _int(o, "window", f"{source} overrun", 1, 100_000)
    late_factor = _float(o, "late_factor", f"{source} overrun", positive=True)
    if late_factor < 1.0:
        raise ConfigError(f"{source} overrun.late_factor: must be >= 1, got {late_factor}")
    tilt = _float(f, "tilt_deg", f"{source} fall", positive=True)
    frac = _float(f, "com_height_fraction", f"{source} fall", positive=True)
    if tilt >= 180.0 or frac >= 1.0:
        raise ConfigError(f"{source} fall: tilt_deg must be < 180 and com_height_fraction < 1")
    late_ticks = _int(o, "late_ticks", f"{source} overrun", 1, window)
    return RuntimeConfig(s["policy"], s["mlockall"], s["gc_freeze"], prio, cpus, late_factor, window, late_ticks,
                         _int(o, "stall_ticks", f"{source} overrun", 1, late_ticks), tilt, frac,
                         _int(f, "confirm_ticks", f"{source} fall", 1, 100_000), state_hz, tuple(wbc), fast_cpus)


@lru_cache(maxsize=4)
def load_runtime(path: str | None = None) -> RuntimeConfig:
    """Load and validate ``config/runtime.toml`` (or the given file). Cached; the result is immutable."""
    p = path or str(config_dir() / "runtime.toml")
    return parse_runtime(load_toml(p), source=p)
