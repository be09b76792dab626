"""The arms' behaviour (issue 25): their goals from the operator's command, the swing while walking, the safe state.

One copy of each rule for both arm paths: the simulator's servos (:mod:`bruce.threads.sim_driver`, every control
tick) and the robot's arms process (:mod:`bruce.hw.arm_process`, 100 Hz). Parameters: ``config/arms.toml``.

- :func:`goals_from_command`: an inactive, missing or invalid ``arms_command`` record means ``robot.toml [arms]
  hold``.
- :class:`ArmSwing`: shoulder pitch offsets [rad] (6, arm joint order, zero but for the two shoulder pitches) that
  swing each arm opposite to the leg on its side, from the walking plan (the ``plan`` record): the arm on the swing
  leg's side goes back while that foot goes forward, as people walk. The legs' angular momentum about the vertical is
  ~ ``m_leg w_hip (v_r - v_l)`` (``v`` the feet's fore-aft speeds relative to the body, ``w_hip`` the hips' half
  width), the arms' ~ ``m_arm w_shoulder r_com (dtheta_r - dtheta_l)``: an arm angle proportional to minus the feet's
  fore-aft separation cancels part of it, with the plan's own timing and amplitude (step length). The separation is
  read ``lead_s`` ahead on the swing reference (the servos lag by their time constant); its offset is slew limited
  (start, stop, flight: the separation is taken as 0 when the plan names no stance leg).
- :class:`ArmSafety`: the stack's damping verdict (a fall, the supervisor's damp, a latched e-stop) latches the arms'
  safe state: torque off (``[safe] torque_off``) or, if not, the goals frozen where the arms are.

Frames: world w (the plan's), heading = the plan's ``yaw_ref``. Units SI.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bruce.config import check_keys, load_toml, number
from bruce.errors import ConfigError
from bruce.model.arms import ArmsConfig, arm_frames
from bruce.shm.schemas import ARM_JOINTS, ARMS_COMMAND, check_record

PITCH = (0, 3)
"""Indices of the two shoulder pitch joints in the arm joint order (right, left)."""


@dataclass(frozen=True)
class ArmSwingParams:
    """``config/arms.toml [swing]``."""

    enabled: bool
    gain_rad_per_m: float      # rad of arm swing per m of fore-aft foot separation
    max_amplitude_rad: float   # |offset| bound per shoulder
    lead_s: float              # s the swing reference is read ahead
    rate_limit_rad_s: float    # slew of the offset
    model_tol_rad: float       # the low level's locked-arm model follows the swing posture in steps of this


@dataclass(frozen=True)
class ArmBehaviour:
    """The parsed ``config/arms.toml``."""

    swing: ArmSwingParams
    safe_torque_off: bool      # the safe state: torque off (True) or goals frozen where the arms are (False)


def _flag(d: dict, key: str, where: str) -> bool:
    if key not in d:
        raise ConfigError(f"{where}: missing key '{key}'")
    if not isinstance(d[key], bool):
        raise ConfigError(f"{where}.{key}: expected true or false, got {d[key]!r}"[:160])
    return bool(d[key])


def load_arm_behaviour(path: str = "arms") -> ArmBehaviour:
    """Parse ``config/arms.toml`` (every key required, unknown keys refused: ConfigError, one line)."""
    d = check_keys(load_toml(path), ("swing", "safe"), "arms.toml")
    for t in ("swing", "safe"):
        if t not in d:
            raise ConfigError(f"arms.toml: no [{t}] table")
    s = check_keys(d["swing"], ("enabled", "gain_rad_per_m", "max_amplitude_rad", "lead_s", "rate_limit_rad_s",
                                "model_tol_rad"), "arms.swing")
    swing = ArmSwingParams(
        _flag(s, "enabled", "arms.swing"),
        float(number(s, "gain_rad_per_m", "arms.swing", lo=0.0, hi=50.0, unit="rad/m")),
        float(number(s, "max_amplitude_rad", "arms.swing", lo=0.0, hi=1.5, unit="rad")),
        float(number(s, "lead_s", "arms.swing", lo=0.0, hi=0.2, unit="s")),
        float(number(s, "rate_limit_rad_s", "arms.swing", lo=0.0, lo_open=True, hi=20.0, unit="rad/s")),
        float(number(s, "model_tol_rad", "arms.swing", lo=0.0, hi=0.5, unit="rad")))
    safe = check_keys(d["safe"], ("torque_off",), "arms.safe")
    return ArmBehaviour(swing, _flag(safe, "torque_off", "arms.safe"))


def goals_from_command(rec: np.void | None, hold: np.ndarray) -> np.ndarray:
    """The arm goals [rad] (6) an ``arms_command`` record asks for: its six goal fields when ``active`` and valid
    (:func:`bruce.shm.schemas.check_record`: in range, finite), else ``hold`` (nothing written yet, ``active`` 0, or
    a bad record: the arms keep the configured posture rather than follow a NaN)."""
    if rec is None or not int(rec["active"]) or check_record(ARMS_COMMAND, rec):
        return hold
    return np.array([float(rec[n]) for n in ARM_JOINTS])


def forward_signs(arms: ArmsConfig) -> np.ndarray:
    """Per shoulder pitch (right, left): +1 if a positive angle moves that arm forward (+x of the base), from the
    kinematics: the pitch axis is -y (right, +1) or +y (left, -1) of the base in the vendor URDF."""
    frames = arm_frames(arms, arms.hold)
    return np.array([-float(np.sign(frames[i][0][1, 2])) for i in PITCH])


def foot_separation(plan: np.void | None, lead_s: float) -> float:
    """How far [m] the right foot is ahead of the left one along the plan's heading (``yaw_ref``): the stance foot
    ``p_w_stance`` against the swing foot's reference ``lead_s`` ahead (position + lead x velocity); 0 without a plan,
    in double support or in flight (``stance_leg`` -1), or for a record that is not finite."""
    if plan is None:
        return 0.0
    leg = int(plan["stance_leg"])
    if leg not in (0, 1):
        return 0.0
    h = np.array([np.cos(float(plan["yaw_ref"])), np.sin(float(plan["yaw_ref"]))])
    swing = plan["p_w_swing_ref"][:2] + lead_s * plan["v_w_swing_ref"][:2]
    ahead = float(h @ (swing - plan["p_w_stance"][:2]))       # swing foot ahead of the stance foot
    if not np.isfinite(ahead):
        return 0.0
    return ahead if leg == 1 else -ahead                      # stance left: the right foot swings


class ArmSwing:
    """The swing offsets (module docstring): :meth:`step` once per arm cycle of ``dt`` [s]."""

    def __init__(self, params: ArmSwingParams, arms: ArmsConfig) -> None:
        self.p = params
        self.sign = forward_signs(arms)
        self.theta = 0.0            # forward angle of the left arm [rad] (the right arm's is -theta)
        self.max_abs = 0.0          # largest |theta| commanded [rad]
        self.offsets = np.zeros(len(arms.joints))

    def target(self, plan: np.void | None) -> float:
        """The left arm's forward angle [rad] the plan asks for (before the slew), within the amplitude bound."""
        if not self.p.enabled:
            return 0.0
        a = self.p.gain_rad_per_m * foot_separation(plan, self.p.lead_s)
        return float(np.clip(a, -self.p.max_amplitude_rad, self.p.max_amplitude_rad))

    def step(self, plan: np.void | None, dt: float) -> np.ndarray:
        """Offsets [rad] (6, arm joint order) to add to the goals for this cycle."""
        lim = self.p.rate_limit_rad_s * dt
        self.theta += float(np.clip(self.target(plan) - self.theta, -lim, lim))
        self.max_abs = max(self.max_abs, abs(self.theta))
        self.offsets[PITCH[0]] = -self.theta * self.sign[0]
        self.offsets[PITCH[1]] = self.theta * self.sign[1]
        return self.offsets


class ArmSafety:
    """The arms' safe state, latched on the first damping verdict until the stack restarts (module docstring).

    :meth:`update` every arm cycle with the verdict and the measured arm angles; then :attr:`torque_on` says whether
    the servos are driven and :meth:`goals` what they track (the frozen posture once safe without torque off)."""

    def __init__(self, torque_off: bool) -> None:
        self.torque_off = torque_off
        self.safe = False
        self.frozen: np.ndarray | None = None    # measured posture at the verdict [rad]

    def update(self, verdict: bool, q_measured: np.ndarray) -> bool:
        """Latch on ``verdict``; returns :attr:`safe`."""
        if verdict and not self.safe:
            self.safe = True
            self.frozen = np.array(q_measured, float)
        return self.safe

    @property
    def torque_on(self) -> bool:
        return not (self.safe and self.torque_off)

    def goals(self, wanted: np.ndarray) -> np.ndarray:
        """``wanted`` until the verdict, then the posture the arms had at it."""
        return wanted if self.frozen is None else self.frozen

