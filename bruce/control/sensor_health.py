"""Sensor health: detect an IMU that stopped delivering frames and foot switches that stick (pure, no I/O).

- **IMU stale**: no fresh IMU sample (``imu_fresh`` = 0 or an unchanged sample time) for ``imu_timeout_s``.
- **Switch stuck closed**: a foot switch reads closed while its foot point is more than ``stuck_height_m`` above the
  lowest stance foot point, for ``stuck_time_s`` (a swing foot cannot touch the ground up there).
- **Switch stuck open**: not detectable from kinematics alone, so not flagged here; the WBC's safety rule (no contact
  for 0.5 s in stance -> damping) covers a foot whose switches all fail open.

Flags (bitmask in ``state.sensor_faults``): bit 0 IMU stale, bits 1-4 switch toe_r, heel_r, toe_l, heel_l stuck closed.
A flag latches until :meth:`SensorHealth.reset`; the high level stops walking on any flag and the low level damps when
the IMU has been stale for ``imu_damp_s`` (orientation is then unknown).
"""

from __future__ import annotations

import os
from dataclasses import dataclass, fields

import numpy as np

from bruce.config import load_toml
from bruce.control.estimator import check_estimator_table
from bruce.errors import ConfigError

IMU_STALE = 1
SWITCH_STUCK = (2, 4, 8, 16)     # toe_r, heel_r, toe_l, heel_l


@dataclass(frozen=True)
class SensorHealthParams:
    """``[sensor_health]`` of ``config/estimator.toml`` (:func:`load_sensor_health_params`; no code defaults)."""

    imu_timeout_s: float           # s without a fresh IMU sample -> IMU stale
    imu_damp_s: float              # s stale -> the orientation is unknown (imu_lost: the low level damps)
    stuck_height_m: float          # m above the lowest stance foot point with the switch closed -> stuck ...
    stuck_time_s: float            # s ... for this long


def load_sensor_health_params(path: str | None = None) -> SensorHealthParams:
    """``[sensor_health]`` of ``config/estimator.toml`` (or ``path``), checked with the rest of that file."""
    d = load_toml(path or "estimator")
    check_estimator_table(d, os.path.basename(path) if path else "estimator.toml")
    t = d.get("sensor_health")
    names = [f.name for f in fields(SensorHealthParams)]
    if not isinstance(t, dict) or any(k not in t for k in names):
        missing = names if not isinstance(t, dict) else [k for k in names if k not in t]
        raise ConfigError(f"estimator.toml [sensor_health]: missing key '{missing[0]}'")
    return SensorHealthParams(**{k: float(t[k]) for k in names})


class SensorHealth:
    def __init__(self, params: SensorHealthParams) -> None:
        self.p = params
        self.flags = 0
        self._t_imu: float | None = None
        self._t_sample_prev: int | None = None
        self._stuck_since: list[float | None] = [None] * 4
        self.imu_stale_s = 0.0

    def reset(self) -> None:
        self.__init__(self.p)

    def update(self, t: float, imu_fresh: bool, t_sample_ns: int, contacts: np.ndarray,
               p_wc: np.ndarray) -> int:
        """One tick: ``contacts`` (4 raw switches), ``p_wc`` (4, 3) the contact points in world. Returns the flags."""
        fresh = bool(imu_fresh) and t_sample_ns != self._t_sample_prev
        self._t_sample_prev = t_sample_ns
        if fresh or self._t_imu is None:
            self._t_imu = t
        self.imu_stale_s = t - self._t_imu
        if self.imu_stale_s > self.p.imu_timeout_s:
            self.flags |= IMU_STALE
        if self.flags & IMU_STALE:
            return self.flags         # foot heights come from a held orientation: no switch verdicts
        z = np.asarray(p_wc, float)[:, 2]
        c = np.asarray(contacts, bool)
        ground = z[c].min() if c.any() else z.min()
        for i in range(4):
            high = c[i] and z[i] - ground > self.p.stuck_height_m
            if high:
                since = self._stuck_since[i]
                if since is None:
                    self._stuck_since[i] = t
                elif t - since >= self.p.stuck_time_s:
                    self.flags |= SWITCH_STUCK[i]
            else:
                self._stuck_since[i] = None
        return self.flags

    @property
    def imu_lost(self) -> bool:
        """The IMU has been silent long enough that the orientation estimate cannot be trusted."""
        return self.imu_stale_s > self.p.imu_damp_s


def describe(flags: int) -> str:
    """Human-readable list of the set flags."""
    names = []
    if flags & IMU_STALE:
        names.append("IMU frames stopped")
    for i, n in enumerate(("toe_r", "heel_r", "toe_l", "heel_l")):
        if flags & SWITCH_STUCK[i]:
            names.append(f"switch {n} stuck closed")
    return ", ".join(names) or "ok"
