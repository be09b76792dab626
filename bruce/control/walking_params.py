"""Parameters of the walking state machine (:class:`bruce.control.walking.WalkingController`) that are not gait
parameters, and their loader: ``config/walking.toml``, every key required and range-checked (units per field: s,
m/s, rad/s, or a fraction)."""

from __future__ import annotations

import os
from dataclasses import dataclass, fields

from bruce.config import check_keys, load_toml, number
from bruce.enums import LEGS
from bruce.errors import ConfigError


@dataclass(frozen=True)
class WalkingParams:
    """Parameters of the state machine that are not gait parameters: ``config/walking.toml``, every key required
    (:func:`load_walking_params`; no field has a code default: the file is the one source, and its comments say why
    each value is what it is)."""

    shift_time: float  # s, CoM shift toward the first stance foot before walking
    shift_fraction: float  # of the way from the feet midpoint to the stance foot
    first_stance: str  # first stance leg when walking straight or turning (lateral command decides)
    settle_time: float  # s, after stopping, the CoM moves back over the feet midpoint in this time
    vx_max: float  # m/s, clamp of the operator's command (the gait's step limits bound it further)
    vy_max: float
    yaw_rate_max: float  # rad/s
    early_touchdown: float  # s, a swing-foot contact counts as touchdown from T_s* - this (and >= T_s_min)
    velocity_ki: float  # per step: integral gain of the velocity calibration (0 disables it)
    velocity_corr_max: float  # m/s, bound of the calibration term
    velocity_err_gate: float  # m/s, per-step velocity error is clipped to this before integration
    velocity_err_reject: float  # m/s, a step whose error exceeds this (a push) is not integrated ...
    velocity_hold: float  # s, ... nor any step ending within this time after it
    flight_timeout: float  # s past the planned flight: a landing-foot contact counts even if never seen open
    dcm_filter_tc: float  # s, gaits with flight: low-pass time constant of the CoM velocity in the DCM
    landing_blank: float  # s after a touchdown in gaits with flight: no re-planning
    landing_predict: float  # s after a touchdown in gaits without flight: the planner's DCM is the LIP prediction
    landing_predict_speed: float  # m/s: ... when the landing foot's estimated speed at touchdown is this or more


WALKING_RANGES: dict[str, tuple[float, float]] = {
    "shift_time": (0.0, 5.0), "shift_fraction": (0.0, 1.0), "settle_time": (0.0, 5.0), "vx_max": (0.0, 2.0),
    "vy_max": (0.0, 2.0), "yaw_rate_max": (0.0, 10.0), "early_touchdown": (0.0, 0.5), "velocity_ki": (0.0, 2.0),
    "velocity_corr_max": (0.0, 2.0), "velocity_err_gate": (0.0, 2.0), "velocity_err_reject": (0.0, 5.0),
    "velocity_hold": (0.0, 10.0), "flight_timeout": (0.0, 1.0), "dcm_filter_tc": (0.0, 1.0),
    "landing_blank": (0.0, 1.0), "landing_predict": (0.0, 1.0), "landing_predict_speed": (0.0, 10.0)}
"""Accepted range of each number of ``config/walking.toml`` [s, m/s, rad/s, 1]: what the state machine can run
with (a negative time or a 1e9 m/s clamp is a typo, not a tuning)."""


def load_walking_params(path: str | None = None) -> WalkingParams:
    """``config/walking.toml`` -> :class:`WalkingParams`: an unknown key, a non-number or a value out of
    :data:`WALKING_RANGES` is a ConfigError naming the file and the key (#19)."""
    where = os.path.basename(path) if path else "walking.toml"
    names = tuple(f.name for f in fields(WalkingParams))
    d = check_keys(load_toml(path or "walking"), names, where)
    missing = [k for k in names if k not in d]
    if missing:
        raise ConfigError(f"{where}: missing key '{missing[0]}' (every key of WalkingParams is required)")
    for k in d:
        if k == "first_stance":
            if d[k] not in LEGS:
                raise ConfigError(f"{where}.first_stance: must be one of {', '.join(LEGS)}, got {d[k]!r}")
        else:
            lo, hi = WALKING_RANGES[k]
            number(d, k, where, lo=lo, hi=hi)
    return WalkingParams(**d)
