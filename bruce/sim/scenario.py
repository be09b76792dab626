"""Simulation scenarios: what the operator commands over time, which pushes hit the robot, on which terrain.

A scenario is pure data. :func:`scenario` builds the named ones; the ``bruce sim`` options override fields.
Times are simulated seconds from the start; velocities are in the heading frame (vx forward, vy left, yaw rate
counter-clockwise).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from bruce.config import load_toml
from bruce.errors import UserError
from bruce.sim.push import PUSH_BODIES, Push
from bruce.shm.schemas import USER
from bruce.sim.terrain import with_seed


@dataclass(frozen=True)
class CommandStep:
    """From time ``t`` on, the operator commands ``walk`` with velocity ``(vx, vy, yaw_rate)`` [m/s, m/s, rad/s]."""

    t: float
    walk: bool
    vx: float = 0.0
    vy: float = 0.0
    yaw_rate: float = 0.0
    gait: str = "walk"


@dataclass(frozen=True)
class SensorFault:
    """A simulated sensor failure from time ``t`` [s] for ``duration`` [s]: ``kind`` ``"imu_stop"`` (the IMU stops
    sending frames: the last sample is repeated, marked not fresh) or ``"switch_stuck"`` (foot switch ``target``,
    one of toe_r, heel_r, toe_l, heel_l, reads closed)."""

    kind: str
    t: float
    target: str = ""
    duration: float = 1e9


@dataclass(frozen=True)
class Scenario:
    name: str
    duration: float
    commands: tuple[CommandStep, ...]
    pushes: tuple[Push, ...] = ()
    terrain: str = "flat"
    description: str = ""
    extra: dict = field(default_factory=dict)
    sensor_faults: tuple[SensorFault, ...] = ()

    def command_at(self, t: float) -> CommandStep:
        """The operator command in force at time ``t``."""
        cur = CommandStep(0.0, False)
        for c in self.commands:
            if c.t <= t + 1e-12:
                cur = c
        return cur


DISSERTATION_PUSHES = (Push(2.0, 12.0, 90.0), Push(4.0, 12.0, -90.0), Push(6.0, 12.0, 0.0), Push(8.0, 12.0, 180.0))
"""Section 4.5.1: 12 N for 0.1 s at t = 2, 4, 6, 8 s to the left, right, forward, backward."""


def _walk(name: str, vx: float = 0.0, vy: float = 0.0, wz: float = 0.0, duration: float = 10.0,
          desc: str = "", **kw) -> Scenario:
    return Scenario(name, duration, (CommandStep(0.0, True, vx, vy, wz),), description=desc, **kw)


SCENARIOS: dict[str, Scenario] = {
    "demo": Scenario(
        "demo", 12.0,
        (CommandStep(0.0, False), CommandStep(0.5, True, 0.3), CommandStep(10.0, True, 0.0), CommandStep(11.0, False)),
        DISSERTATION_PUSHES,
        description="stand, walk forward at 0.3 m/s, survive the dissertation's four 12 N pushes, stop and stand"),
    "stand": Scenario("stand", 10.0, (CommandStep(0.0, False),), description="balance on both feet"),
    "walk": _walk("walk", 0.3, desc="walk forward at 0.3 m/s"),
    "push": _walk("push", 0.3, pushes=DISSERTATION_PUSHES,
                  desc="walk at 0.3 m/s; 12 N 0.1 s pushes at 2, 4, 6, 8 s: left, right, forward, backward"),
    "backward": _walk("backward", -0.2, desc="walk backward at 0.2 m/s"),
    "sideways": _walk("sideways", 0.0, 0.1, desc="walk sideways (left) at 0.1 m/s"),
    "turn": _walk("turn", 0.0, 0.0, 0.3, desc="turn in place at 0.3 rad/s"),
    "march": _walk("march", 0.0, desc="step in place"),
    "slats": _walk("slats", 0.3, terrain="slats", desc="walk at 0.3 m/s over random 1 cm slats (fig. 4.7a)"),
    "transition": Scenario(
        "transition", 10.0,
        (CommandStep(0.0, True, 0.3, gait="walk"), CommandStep(3.0, True, 0.3, gait="run"),
         CommandStep(7.0, True, 0.3, gait="walk")),
        description="walk at 0.3 m/s, switch to running at 3 s and back to walking at 7 s while moving"),
    "seesaw": Scenario(
        "seesaw", 10.0, (CommandStep(0.0, False),), terrain="seesaw",
        description="chapter 2 kinematic seesaw balancing: the board tilts +-10 deg at 0.5 Hz from t = 1 s, the torso "
                    "stays upright (IMU-estimated board orientation, leg IK)",
        extra={"pipeline": "seesaw", "seesaw": {"amp_deg": 10.0, "freq_hz": 0.5, "t0": 1.0, "ramp": 1.0}}),
    "openloop": Scenario(
        "openloop", 10.0, (CommandStep(0.0, False),),
        description="chapter 2 open-loop LIP walking: 0.1 m/s forward with 0.1 rad/s yaw (fig. 2.8) tracked by IK "
                    "alone, no feedback",
        extra={"pipeline": "openloop"}),
}


def scenario(name: str) -> Scenario:
    """The named scenario, or :class:`UserError` listing the names."""
    try:
        return SCENARIOS[name]
    except KeyError:
        raise UserError(f"unknown scenario {name!r} (choose from {', '.join(SCENARIOS)})") from None


def parse_push(text: str) -> Push:
    """``T:F:ANGLE[:DUR[:BODY]]`` -> :class:`Push` (seconds, newtons, degrees in the heading frame, seconds; BODY one
    of :data:`bruce.sim.push.PUSH_BODIES`, default torso)."""
    parts = text.split(":")
    if len(parts) not in (3, 4, 5):
        raise UserError(f"--push {text!r}: expected T:F:ANGLE[:DUR[:BODY]]")
    body = parts.pop() if len(parts) == 5 else "torso"
    if body not in PUSH_BODIES:
        raise UserError(f"--push {text!r}: BODY must be one of {', '.join(PUSH_BODIES)}")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        raise UserError(f"--push {text!r}: T, F, ANGLE, DUR must be numbers") from None
    if any(v != v or abs(v) == float("inf") for v in vals):
        raise UserError(f"--push {text!r}: values must be finite")
    t, f, a = vals[:3]
    dur = vals[3] if len(vals) == 4 else 0.1
    lim = push_limits()
    if t < 0 or f < 0 or dur <= 0:
        raise UserError(f"--push {text!r}: need T >= 0, F >= 0, DUR > 0")
    if f > lim["force_max"] or dur > lim["duration_max"]:
        raise UserError(f"--push {text!r}: F must be at most {lim['force_max']:g} N and DUR at most "
                        f"{lim['duration_max']:g} s (config/sim.toml [pushes])")
    return Push(t, f, a, dur, body)


def push_limits() -> dict[str, float]:
    """Largest push force [N] and duration [s] accepted anywhere (``[pushes]`` of config/sim.toml)."""
    cfg = load_toml("sim")["pushes"]
    return {"force_max": float(cfg["force_max"]), "duration_max": float(cfg["duration_max"])}


def duration_max() -> float:
    """Longest simulated run accepted [s] (``[run] duration_max`` of config/sim.toml)."""
    return float(load_toml("sim")["run"]["duration_max"])


@dataclass(frozen=True)
class RandomPushes:
    """``n`` pushes of uniform random force in ``[f_min, f_max]`` [N] and duration in ``[dur_min, dur_max]`` [s]."""

    n: int
    f_min: float
    f_max: float
    dur_min: float
    dur_max: float


def parse_random_pushes(text: str) -> RandomPushes:
    """``N:FMIN-FMAX:DURMIN-DURMAX`` -> :class:`RandomPushes` (:class:`UserError` on a bad spec)."""
    usage = f"--random-pushes {text!r}: expected N:FMIN-FMAX:DURMIN-DURMAX with N >= 1, 0 <= FMIN <= FMAX, " \
            "0 < DURMIN <= DURMAX (e.g. 5:10-15:0.1-0.2)"
    parts = text.split(":")
    try:
        n = int(parts[0])
        (f0, f1), (d0, d1) = ([float(x) for x in p.split("-")] for p in parts[1:3])
    except (ValueError, IndexError):
        raise UserError(usage) from None
    if len(parts) != 3 or n < 1 or not (0 <= f0 <= f1 < float("inf")) or not (0 < d0 <= d1 < float("inf")):
        raise UserError(usage)
    lim = push_limits()
    if f1 > lim["force_max"] or d1 > lim["duration_max"] or n > 10_000:
        raise UserError(f"--random-pushes {text!r}: at most 10000 pushes, FMAX <= {lim['force_max']:g} N and "
                        f"DURMAX <= {lim['duration_max']:g} s (config/sim.toml [pushes])")
    return RandomPushes(n, f0, f1, d0, d1)


def random_pushes(spec: RandomPushes, duration: float, seed: int) -> tuple[Push, ...]:
    """``spec.n`` pushes at uniform random times in the window of ``[pushes]`` of config/sim.toml (from
    ``random_t_start`` to ``duration - random_end_margin`` [s]), angles in [-180, 180) deg, forces, durations and
    bodies (:data:`~bruce.sim.push.PUSH_BODIES`) uniform; the same for the same ``seed``. Sorted by time."""
    cfg = load_toml("sim")["pushes"]
    t0, t1 = float(cfg["random_t_start"]), duration - float(cfg["random_end_margin"])
    if t1 <= t0:
        raise UserError(f"--random-pushes: the run ({duration:g} s) is too short for the push window "
                        f"({t0:g} s to {cfg['random_end_margin']:g} s before the end, config/sim.toml [pushes])")
    rng = np.random.default_rng(seed)
    names = tuple(PUSH_BODIES)
    ts = np.sort(rng.uniform(t0, t1, spec.n))
    out = []
    for t in ts:
        f = rng.uniform(spec.f_min, spec.f_max)
        a = rng.uniform(-180.0, 180.0)
        d = rng.uniform(spec.dur_min, spec.dur_max)
        out.append(Push(round(float(t), 4), round(float(f), 3), round(float(a), 2), round(float(d), 4),
                        names[int(rng.integers(len(names)))]))
    return tuple(out)


def parse_sensor_fault(text: str) -> SensorFault:
    """``imu_stop@T[:DUR]`` or ``switch_stuck@T:POINT[:DUR]`` -> :class:`SensorFault`."""
    kind, sep, rest = text.partition("@")
    parts = rest.split(":")
    fault = None
    try:
        if kind == "imu_stop" and sep and len(parts) in (1, 2):
            fault = SensorFault(kind, float(parts[0]), "", float(parts[1]) if len(parts) == 2 else 1e9)
        if kind == "switch_stuck" and sep and len(parts) in (2, 3) and parts[1] in ("toe_r", "heel_r", "toe_l",
                                                                                  "heel_l"):
            fault = SensorFault(kind, float(parts[0]), parts[1], float(parts[2]) if len(parts) == 3 else 1e9)
    except ValueError:
        pass
    if fault is not None:
        t, dur = fault.t, fault.duration  # T >= 0 and DUR > 0, finite (a NaN time is never reached: a silent no-op)
        if 0.0 <= t < float("inf") and 0.0 < dur < float("inf"):
            return fault
        raise UserError(f"--sensor-fault {text!r}: T must be a finite time >= 0 and DUR a finite duration > 0")
    raise UserError(f"--sensor-fault {text!r}: expected imu_stop@T[:DUR] or switch_stuck@T:POINT[:DUR] with POINT "
                    "one of toe_r, heel_r, toe_l, heel_l")


def with_overrides(base: Scenario, duration: float | None = None, vx: float | None = None, vy: float | None = None,
                   yaw_rate: float | None = None, pushes: list[Push] | None = None, terrain: str | None = None,
                   gait: str | None = None, sensor_faults: list[SensorFault] | None = None,
                   random: RandomPushes | None = None, seed: int = 0, terrain_seed: int | None = None) -> Scenario:
    """Apply command-line overrides. A velocity override replaces every walking command's velocity. ``pushes`` and
    the ``random`` pushes (:func:`random_pushes` with ``seed``, over the final duration) together replace the
    scenario's pushes. ``terrain_seed`` makes the terrain ``NAME@SEED`` (:func:`bruce.sim.terrain.with_seed`)."""
    s = base
    for name, v in (("vx", vx), ("vy", vy), ("yaw_rate", yaw_rate)):
        f = USER.by_name[name]  # the operator's bounds: the planner rejects a user record outside them (#19)
        if v is not None and not f.lo <= v <= f.hi:
            raise UserError(f"--{name.replace('_', '-')} {v:g} {f.unit} is out of range {f.range_text()} (the user "
                            "segment's bounds)")
    if vx is not None or vy is not None or yaw_rate is not None:
        moving = [c for c in s.commands if c.walk and (c.vx or c.vy or c.yaw_rate)]
        targets = moving or [c for c in s.commands if c.walk]
        if not targets:
            raise UserError(f"scenario {s.name!r} never walks: velocity options need a walking scenario "
                            "(e.g. --scenario walk)")
        ids = {id(c) for c in targets}
        s = replace(s, commands=tuple(
            replace(c, vx=c.vx if vx is None else vx, vy=c.vy if vy is None else vy,
                    yaw_rate=c.yaw_rate if yaw_rate is None else yaw_rate) if id(c) in ids else c
            for c in s.commands))
    if gait is not None:
        s = replace(s, commands=tuple(replace(c, gait=gait) for c in s.commands))
    if duration is not None:
        if duration <= 0:
            raise UserError(f"--duration must be > 0, got {duration}")
        s = replace(s, duration=duration)
    if random is not None:
        pushes = sorted(list(pushes or []) + list(random_pushes(random, s.duration, seed)), key=lambda p: p.t)
    if pushes:
        s = replace(s, pushes=tuple(pushes))
    if terrain is not None:
        s = replace(s, terrain=terrain)
    if terrain_seed is not None:
        s = replace(s, terrain=with_seed(s.terrain, terrain_seed))
    if sensor_faults:
        s = replace(s, sensor_faults=tuple(sensor_faults))
    return s


def scenario_to_json(s: Scenario) -> str:
    """Serialise a scenario (to hand it to the driver process)."""
    import json
    from dataclasses import asdict

    return json.dumps(asdict(s))


def scenario_from_json(text: str) -> Scenario:
    """Inverse of :func:`scenario_to_json`."""
    import json

    d = json.loads(text)
    return Scenario(d["name"], float(d["duration"]), tuple(CommandStep(**c) for c in d["commands"]),
                    tuple(Push(**p) for p in d["pushes"]), d["terrain"], d.get("description", ""),
                    d.get("extra", {}), tuple(SensorFault(**f) for f in d.get("sensor_faults", ())))
