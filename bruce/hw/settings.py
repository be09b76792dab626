"""``config/hardware.toml`` as typed, immutable settings (see the file for the meaning and source of each)."""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any

from bruce.config import load_toml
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
class HardwareSettings:
    bear: BearSettings
    imu: ImuSettings
    driver: DriverSettings
    can: CanSettings
    calibration: CalibrationSettings = CalibrationSettings()

    def with_(self, **sections: dict[str, Any]) -> "HardwareSettings":
        """A copy with some fields of some sections replaced: ``s.with_(bear={"retries": 3})``."""
        out = self
        for name, kw in sections.items():
            out = replace(out, **{name: replace(getattr(out, name), **kw)})
        return out


def _section(cls, data: dict[str, Any], name: str):
    known = {f.name: f for f in fields(cls)}
    unknown = set(data) - set(known)
    if unknown:
        raise ConfigError(f"hardware.toml [{name}]: unknown keys {sorted(unknown)}")
    kw = {k: tuple(v) if isinstance(v, list) and k.startswith(("gains", "ids", "jig")) else v for k, v in data.items()}
    return cls(**kw)


def load_hardware(path: str = "hardware") -> HardwareSettings:
    """Parse ``config/hardware.toml`` (or ``path``)."""
    d = load_toml(path)
    s = HardwareSettings(bear=_section(BearSettings, d.get("bear", {}), "bear"),
                         imu=_section(ImuSettings, d.get("imu", {}), "imu"),
                         driver=_section(DriverSettings, d.get("driver", {}), "driver"),
                         can=_section(CanSettings, d.get("can", {}), "can"),
                         calibration=_section(CalibrationSettings, d.get("calibration", {}), "calibration"))
    if s.bear.mode not in ("torque", "force"):
        raise ConfigError(f"hardware.toml [bear] mode must be 'torque' or 'force', got {s.bear.mode!r}")
    if s.can.variant not in ("mini-cheetah", "current-reply"):
        raise ConfigError(f"hardware.toml [can] variant must be 'mini-cheetah' or 'current-reply', got {s.can.variant!r}")
    if s.bear.backend not in ("bear", "can"):
        raise ConfigError(f"hardware.toml [bear] backend must be 'bear' or 'can', got {s.bear.backend!r}")
    return s
