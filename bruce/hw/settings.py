"""``config/hardware.toml`` as typed, immutable settings (see the file for the meaning and source of each).

The classes have no code defaults: every key of every section is required in the file (its one source), and each
value's type comes from its field's annotation."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import math

from bruce.config import check_keys, load_toml, number
from bruce.errors import ConfigError


@dataclass(frozen=True)
class BearSettings:
    backend: str
    port: str
    baud: int
    mode: str
    timeout_margin_s: float
    retries: int
    ping_attempts: int
    ping_interval_s: float
    verify_attempts: int
    watchdog_us: int
    status_every: int
    max_consecutive_misses: int
    limit_velocity_max: float
    limit_acc_max: float
    gains_position: tuple[float, ...]
    gains_velocity: tuple[float, ...]
    gains_force: tuple[float, ...]
    gains_iq: tuple[float, ...]
    gains_id: tuple[float, ...]


@dataclass(frozen=True)
class ImuSettings:
    port: str
    baud: int
    cooling: int
    keepalive_s: float
    stale_s: float
    start_timeout_s: float
    check_frames: int
    check_max_std: float
    calibration_timeout_s: float


@dataclass(frozen=True)
class DriverSettings:
    rate_hz: float
    command_deadline_s: float
    joint_deadline_s: float
    stale_latch_s: float
    damping_kd: float
    ramp_s: float
    ramp_kp: float
    ramp_kd: float


@dataclass(frozen=True)
class CanSettings:
    variant: str
    interface: str
    channel: str
    bitrate: int
    host_id: int
    timeout_s: float
    max_consecutive_misses: int
    ids: tuple[int, ...]
    p_max: Any
    v_max: Any
    kp_max: Any
    kd_max: Any
    t_max: Any
    i_max: Any
    kt: Any
    force_kp: Any
    force_kd: Any


@dataclass(frozen=True)
class CalibrationSettings:
    jig_right: tuple[float, ...]
    jig_left: tuple[float, ...]
    samples: int


@dataclass(frozen=True)
class HealthSettings:
    """Actuator temperature / bus voltage rules (bruce.hw.health.PowerGuard) and the bring-up torque scale."""

    temp_derate_c: float
    temp_damp_c: float
    volt_derate_v: float
    volt_damp_v: float
    derate_scale: float
    hysteresis_c: float
    hysteresis_v: float
    confirm_cycles: int
    bringup_torque_scale: float


@dataclass(frozen=True)
class HardwareSettings:
    bear: BearSettings
    imu: ImuSettings
    driver: DriverSettings
    can: CanSettings
    calibration: CalibrationSettings
    health: HealthSettings

    def with_(self, **sections: dict[str, Any]) -> "HardwareSettings":
        """A copy with some fields of some sections replaced: ``s.with_(bear={"retries": 3})``."""
        out = self
        for name, kw in sections.items():
            out = replace(out, **{name: replace(getattr(out, name), **kw)})
        return out


# Sanity ranges (lo, hi, lo_open, unit) of the numeric keys: they catch a typo, a unit slip or a value that switches a
# protection off (watchdog_us = 0, command_deadline_s = 1e9, stale_latch_s = inf), not tuning.
RANGES: dict[str, dict[str, tuple[float, float, bool, str]]] = {
    "bear": {"baud": (9600, 12e6, False, "baud"), "timeout_margin_s": (0, 0.1, True, "s"),
             "retries": (0, 10, False, ""),
             "ping_attempts": (1, 100, False, ""), "ping_interval_s": (0, 5, False, "s"),
             "verify_attempts": (1, 100, False, ""),
             "watchdog_us": (1000, 200_000, False, "us"),  # 0 would disable the actuator watchdog
             "status_every": (1, 100_000, False, "cycles"), "max_consecutive_misses": (1, 1000, False, "cycles"),
             "limit_velocity_max": (0, 1000, True, "rad/s"), "limit_acc_max": (0, 1e5, True, "rad/s^2")},
    "imu": {"baud": (9600, 12e6, False, "baud"), "cooling": (0, 10, False, ""), "keepalive_s": (0, 60, True, "s"),
            "stale_s": (0, 1, True, "s"), "start_timeout_s": (0, 600, True, "s"), "check_frames": (1, 1e6, False, ""),
            "check_max_std": (0, 100, True, "m/s^2"), "calibration_timeout_s": (0, 3600, True, "s")},
    "driver": {"rate_hz": (1, 10_000, False, "Hz"), "command_deadline_s": (0, 1.0, True, "s"),
               "joint_deadline_s": (0, 1.0, True, "s"), "stale_latch_s": (0, 60, True, "s"),
               "damping_kd": (0, 100, False, "N m s/rad"), "ramp_s": (0, 60, True, "s"),
               "ramp_kp": (0, 1000, False, "N m/rad"), "ramp_kd": (0, 100, False, "N m s/rad")},
    "can": {"bitrate": (10_000, 8e6, False, "bit/s"), "host_id": (0, 0x7FF, False, ""),
            "timeout_s": (0, 1, True, "s"), "max_consecutive_misses": (1, 1000, False, "cycles")},
    "calibration": {"samples": (1, 10_000, False, "")},
    "health": {"temp_derate_c": (20, 125, False, "degC"), "temp_damp_c": (20, 125, False, "degC"),
               "volt_derate_v": (6, 60, False, "V"), "volt_damp_v": (6, 60, False, "V"),
               "derate_scale": (0, 1, True, ""), "hysteresis_c": (0, 50, False, "degC"),
               "hysteresis_v": (0, 10, False, "V"), "confirm_cycles": (1, 100_000, False, "cycles"),
               "bringup_torque_scale": (0, 1, True, "")},
}


def _check_value(cls_field, v: Any, label: str) -> Any:
    """One value checked against its field's annotation: ``str``, ``int``, ``float``, ``tuple[...]`` of numbers, or
    ``Any`` (a number or a list of them, one per actuator)."""
    kind = str(cls_field.type)
    if kind == "str":
        if not isinstance(v, str):
            raise ConfigError(f"{label}: must be a string, got {v!r}"[:160])
        return v
    if kind.startswith("tuple") or isinstance(v, list):
        if not isinstance(v, list) or not v or any(isinstance(x, bool) or not isinstance(x, (int, float))
                                                   or not math.isfinite(x) for x in v):
            raise ConfigError(f"{label}: must be a list of finite numbers, got {v!r}"[:160])
        return tuple(v) if kind.startswith("tuple") else v
    want_int = kind == "int"
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (want_int and not isinstance(v, int)):
        raise ConfigError(f"{label}: must be {'an integer' if want_int else 'a number'}, got {v!r}"[:160])
    if not math.isfinite(v):
        raise ConfigError(f"{label}: must be finite, got {v!r}")
    return v


def _section(cls, data: dict[str, Any], name: str):
    known = {f.name: f for f in fields(cls)}
    check_keys(data, tuple(known), f"hardware.toml [{name}]")
    missing = [k for k in known if k not in data]
    if missing:
        raise ConfigError(f"hardware.toml [{name}]: missing key '{missing[0]}' (every key is required)")
    kw = {k: _check_value(known[k], v, f"hardware.toml [{name}] {k}") for k, v in data.items()}
    for k, (lo, hi, lo_open, unit) in RANGES.get(name, {}).items():
        if k in kw:
            number(kw, k, f"hardware.toml [{name}]", lo=lo, hi=hi, lo_open=lo_open, unit=unit)
    for k, v in kw.items():  # the CAN scaling limits and the like: one positive number or a list of them
        if known[k].type == "Any" and any(x <= 0 for x in (v if isinstance(v, list) else [v])):
            raise ConfigError(f"hardware.toml [{name}] {k}: must be > 0, got {v!r}")
    return cls(**kw)


def load_hardware(path: str = "hardware") -> HardwareSettings:
    """Parse ``config/hardware.toml`` (or ``path``)."""
    d = load_toml(path)
    # [dynamixel] is the arms' driver's own table (bruce/hw/dynamixel_driver.py checks it)
    check_keys(d, ("bear", "imu", "driver", "can", "calibration", "dynamixel", "health"), "hardware.toml")
    s = HardwareSettings(bear=_section(BearSettings, d.get("bear", {}), "bear"),
                         imu=_section(ImuSettings, d.get("imu", {}), "imu"),
                         driver=_section(DriverSettings, d.get("driver", {}), "driver"),
                         can=_section(CanSettings, d.get("can", {}), "can"),
                         calibration=_section(CalibrationSettings, d.get("calibration", {}), "calibration"),
                         health=_section(HealthSettings, d.get("health", {}), "health"))
    h = s.health
    if not (h.temp_derate_c < h.temp_damp_c and h.volt_derate_v > h.volt_damp_v):
        raise ConfigError("hardware.toml [health]: derating must come first: temp_derate_c < temp_damp_c and "
                          "volt_derate_v > volt_damp_v")
    if s.bear.mode not in ("torque", "force"):
        raise ConfigError(f"hardware.toml [bear] mode must be 'torque' or 'force', got {s.bear.mode!r}")
    if s.can.variant not in ("mini-cheetah", "current-reply"):
        raise ConfigError(f"hardware.toml [can] variant must be 'mini-cheetah' or 'current-reply', got {s.can.variant!r}")
    if s.bear.backend not in ("bear", "can"):
        raise ConfigError(f"hardware.toml [bear] backend must be 'bear' or 'can', got {s.bear.backend!r}")
    return s
