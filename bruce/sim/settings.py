"""Simulator settings from ``config/sim.toml`` (physics rate, driver fallback, IMU noise, terrain parameters)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from bruce.config import check_keys, load_toml, number
from bruce.errors import ConfigError


@dataclass(frozen=True)
class SimSettings:
    """``config/sim.toml`` as :func:`load_sim_settings` reads it (no code defaults: the file is the one source)."""

    timestep: float                # s, physics step
    control_rate_hz: float         # Hz, the driver's tick
    contact_solref: str            # MuJoCo solref of the contacts
    start_height_margin: float     # m, the robot starts this far above the ground
    command_deadline_s: float      # s, a command older than this (receiver's clock) is stale: damping
    damping_kd: float              # N m s/rad, the damping command
    accel_noise_std: float         # m/s^2, white noise of the simulated accelerometer
    gyro_noise_std: float          # rad/s, white noise of the simulated gyro
    accel_bias: np.ndarray         # m/s^2 (3), base frame
    gyro_bias: np.ndarray          # rad/s (3), base frame
    seed: int                      # of the IMU noise
    terrain: dict[str, Any]        # the [terrain.<name>] tables (bruce.sim.terrain reads them)

    @property
    def substeps(self) -> int:
        """Physics steps per control tick."""
        return int(round(1.0 / (self.timestep * self.control_rate_hz)))

    @property
    def control_dt(self) -> float:
        return self.substeps * self.timestep


TERRAIN_KEYS: dict[str, tuple[str, ...]] = {
    "slats": ("height", "count", "length_range", "gap_range", "start_x", "width", "seed"),
    "seesaw": ("length", "width", "thickness", "pivot_height"),
    "rough": ("amplitude", "level", "spacing", "correlation", "x_range", "y_range", "flat_radius", "blend", "seed"),
    "soft": ("thickness", "size", "solref", "solimp"),
    "sliding": ("count", "length", "width", "thickness", "mass", "start_x", "gap_range", "floor_friction", "seed"),
}
"""The ``[terrain.<name>]`` tables of ``config/sim.toml`` and their keys (read by :mod:`bruce.sim.terrain`): a typo
is an error at load, not a terrain silently built from another value (#19)."""


def load_sim_settings(path: str | None = None, **overrides: Any) -> SimSettings:
    """Parse ``config/sim.toml`` (or ``path``); keyword overrides replace single fields."""
    d = load_toml(path or "sim")
    # typed and range-checked, unknown keys refused (#19): the bounds are sanity bounds, not tuning
    check_keys(d, ("physics", "driver", "imu", "terrain", "pushes", "realism", "run"), "sim.toml")
    for sec, keys in (("physics", ("timestep", "control_rate_hz", "contact_solref", "start_height_margin")),
                      ("driver", ("command_deadline_s", "damping_kd")),
                      ("imu", ("accel_noise_std", "gyro_noise_std", "accel_bias", "gyro_bias", "seed"))):
        check_keys(d.get(sec, {}), keys, f"sim.toml [{sec}]")
    for name, t in check_keys(d.get("terrain", {}), tuple(TERRAIN_KEYS), "sim.toml [terrain]").items():
        check_keys(t, TERRAIN_KEYS[name], f"sim.toml [terrain.{name}]")
    pu = check_keys(d.get("pushes", {}), ("random_t_start", "random_end_margin", "force_max", "duration_max"),
                    "sim.toml [pushes]")
    for k, lo, hi in (("random_t_start", 0.0, 1e5), ("random_end_margin", 0.0, 1e5), ("force_max", 0.0, 1e4),
                      ("duration_max", 0.0, 1e3)):
        if k in pu:
            number(pu, k, "sim.toml [pushes]", lo=lo, hi=hi, lo_open=k in ("force_max", "duration_max"))
    run = check_keys(d.get("run", {}), ("duration_max",), "sim.toml [run]")
    if "duration_max" in run:
        number(run, "duration_max", "sim.toml [run]", lo=0.0, lo_open=True, hi=1e7, unit="s")
    ph, dr, imu = d.get("physics", {}), d.get("driver", {}), d.get("imu", {})
    number(ph, "timestep", "sim.toml physics", lo=0.0, lo_open=True, hi=0.01, unit="s")
    number(ph, "control_rate_hz", "sim.toml physics", lo=1.0, hi=10_000.0, unit="Hz")
    number(ph, "start_height_margin", "sim.toml physics", lo=0.0, hi=0.5, unit="m")
    number(dr, "command_deadline_s", "sim.toml driver", lo=0.0, lo_open=True, hi=1.0, unit="s")
    number(dr, "damping_kd", "sim.toml driver", lo=0.0, hi=100.0, unit="N m s/rad")
    number(imu, "accel_noise_std", "sim.toml imu", lo=0.0, hi=100.0, unit="m/s^2")
    number(imu, "gyro_noise_std", "sim.toml imu", lo=0.0, hi=100.0, unit="rad/s")
    number(imu, "seed", "sim.toml imu", lo=0, integer=True)
    try:
        s = dict(timestep=float(ph["timestep"]), control_rate_hz=float(ph["control_rate_hz"]),
                 contact_solref=str(ph["contact_solref"]), start_height_margin=float(ph["start_height_margin"]),
                 command_deadline_s=float(dr["command_deadline_s"]), damping_kd=float(dr["damping_kd"]),
                 accel_noise_std=float(imu["accel_noise_std"]), gyro_noise_std=float(imu["gyro_noise_std"]),
                 accel_bias=np.asarray(imu["accel_bias"], float), gyro_bias=np.asarray(imu["gyro_bias"], float),
                 seed=int(imu["seed"]), terrain=dict(d.get("terrain", {})))
    except (KeyError, TypeError, ValueError) as e:
        raise ConfigError(f"sim.toml: bad or missing entry: {e}") from None
    s.update(overrides)
    out = SimSettings(**s)
    n = 1.0 / (out.timestep * out.control_rate_hz)
    if out.timestep <= 0 or abs(n - round(n)) > 1e-9 or round(n) < 1:
        raise ConfigError("sim.toml: 1/(timestep*control_rate_hz) must be a positive integer")
    return out
