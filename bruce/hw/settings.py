"""``config/hardware.toml`` as typed, immutable settings (see the file for the meaning and source of each)."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

import math

from bruce.config import check_keys, load_toml, number
from bruce.errors import ConfigError


@dataclass(frozen=True)
class BearSettings:
    backend: str = "bear"
    port: str = "/dev/bruce-bear"
    baud: int = 8_000_000
    mode: str = "torque"
    timeout_margin_s: float = 0.002
    retries: int = 1
    ping_attempts: int = 5
    ping_interval_s: float = 0.05
    verify_attempts: int = 3
    watchdog_us: int = 20000
    status_every: int = 50
    max_consecutive_misses: int = 10
    limit_velocity_max: float = 100.0
    limit_acc_max: float = 1000.0
    gains_position: tuple[float, ...] = (60.0, 0.0, 1.0)
    gains_velocity: tuple[float, ...] = (1.0, 0.0, 0.0)
    gains_force: tuple[float, ...] = (10.0, 0.0, 1.0)
    gains_iq: tuple[float, ...] = (0.277, 0.061, 0.0)
    gains_id: tuple[float, ...] = (0.277, 0.061, 0.0)


@dataclass(frozen=True)
class ImuSettings:
    port: str = "/dev/bruce-sense"
    baud: int = 115200
    cooling: int = 0
    keepalive_s: float = 1.0
    stale_s: float = 0.01
    start_timeout_s: float = 3.0
    check_frames: int = 500
    check_max_std: float = 1.0
    calibration_timeout_s: float = 20.0


@dataclass(frozen=True)
class DriverSettings:
    rate_hz: float = 1000.0
    command_deadline_s: float = 0.010
    joint_deadline_s: float = 0.02
    stale_latch_s: float = 0.5
    damping_kd: float = 0.5
    ramp_s: float = 3.0
    ramp_kp: float = 60.0
    ramp_kd: float = 1.0


@dataclass(frozen=True)
class CanSettings:
    variant: str = "mini-cheetah"
    interface: str = "socketcan"
    channel: str = "can0"
    bitrate: int = 1_000_000
    host_id: int = 0
    timeout_s: float = 0.002
    max_consecutive_misses: int = 10
    ids: tuple[int, ...] = tuple(range(1, 11))
    p_max: Any = 12.5
    v_max: Any = 45.0
    kp_max: Any = 500.0
    kd_max: Any = 5.0
    t_max: Any = 18.0
    i_max: Any = 40.0
    kt: Any = 0.35
    force_kp: Any = 3.5
    force_kd: Any = 0.35


@dataclass(frozen=True)
class CalibrationSettings:
    jig_right: tuple[float, ...] = (1.5707963267948966, -0.0391, 0.0391, -0.2945, 0.0)
    jig_left: tuple[float, ...] = (1.5707963267948966, -0.0391, 0.0391, 0.2945, 0.0)
    samples: int = 10


@dataclass(frozen=True)
class HealthSettings:
    """Actuator temperature / bus voltage rules (bruce.hw.health.PowerGuard) and the bring-up torque scale."""

    temp_derate_c: float = 70.0
    temp_damp_c: float = 80.0
    volt_derate_v: float = 14.5
    volt_damp_v: float = 13.5
    derate_scale: float = 0.5
    hysteresis_c: float = 5.0
    hysteresis_v: float = 0.3
    confirm_cycles: int = 100
    bringup_torque_scale: float = 0.2


@dataclass(frozen=True)
class HardwareSettings:
    bear: BearSettings
    imu: ImuSettings
    driver: DriverSettings
    can: CanSettings
    calibration: CalibrationSettings = CalibrationSettings()
    health: HealthSettings = HealthSettings()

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
    """Type of one value from its dataclass field's default: str, int, float, tuple of numbers, number-or-list."""
    default = cls_field.default
    if isinstance(default, str):
        if not isinstance(v, str):
            raise ConfigError(f"{label}: must be a string, got {v!r}"[:160])
        return v
    if isinstance(default, tuple) or isinstance(v, list):
        if not isinstance(v, list) or not v or any(isinstance(x, bool) or not isinstance(x, (int, float))
                                                   or not math.isfinite(x) for x in v):
            raise ConfigError(f"{label}: must be a list of finite numbers, got {v!r}"[:160])
        return tuple(v) if isinstance(default, tuple) else v
    want_int = isinstance(default, int) and not isinstance(default, bool)
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (want_int and not isinstance(v, int)):
        raise ConfigError(f"{label}: must be {'an integer' if want_int else 'a number'}, got {v!r}"[:160])
    if not math.isfinite(v):
        raise ConfigError(f"{label}: must be finite, got {v!r}")
    return v


def _section(cls, data: dict[str, Any], name: str):
    known = {f.name: f for f in fields(cls)}
    check_keys(data, tuple(known), f"hardware.toml [{name}]")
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
