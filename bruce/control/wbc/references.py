"""The references the whole-body controller tracks (produced by the planner / balance controller)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bruce.control.rotations import rot_z, yaw_of
from bruce.enums import Phase


@dataclass
class WbcReferences:
    """References for one WBC tick. All in the world frame unless stated; per-leg arrays are (right, left).

    phase
        :class:`bruce.control.contact.Phase`: ``DOUBLE`` (0), ``RIGHT_STANCE`` (1), ``LEFT_STANCE`` (2),
        ``FLIGHT`` (3). It selects the task weights/gains and which contact points may carry force.
    p_com, v_com, a_com
        CoM position [m], velocity [m/s] and feed-forward acceleration [m/s^2] (linear-momentum task,
        ``l_dot_des = m (a_com + Kp (p_com - c) + Kd (v_com - cdot))``; in single stance the horizontal Kp is small,
        so mostly the velocity is tracked, dissertation 4.4.2).
    R_torso, w_torso, dw_torso
        Torso (base) orientation reference (3x3, world), its angular velocity and acceleration in world axes
        (dissertation 4.28 with the error expressed in world axes; all three angles controlled).
    p_ankle, v_ankle, a_ankle
        (2, 3): swing ankle-centre position [m], velocity, acceleration. Only a leg whose phase makes it swing uses
        them (e.g. ``p_ankle[1]`` in ``RIGHT_STANCE``); the stance leg's rows are ignored.
    foot_yaw, foot_yaw_rate, foot_pitch
        (2,): swing foot heading [rad] about world z, its rate [rad/s], and the sole pitch [rad] about the foot's
        lateral axis (0 = level sole). The foot's roll is never controlled (5-DoF legs).
    gait
        Active gait id (:func:`bruce.control.gaits.gait_id`): selects a gait's own task tables where wbc.toml has
        ``[gait.<name>.phase.<phase>]`` (0 = the base tables).
    """

    phase: int = int(Phase.DOUBLE)
    p_com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    v_com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    a_com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    R_torso: np.ndarray = field(default_factory=lambda: np.eye(3))
    w_torso: np.ndarray = field(default_factory=lambda: np.zeros(3))
    dw_torso: np.ndarray = field(default_factory=lambda: np.zeros(3))
    p_ankle: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    v_ankle: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    a_ankle: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    foot_yaw: np.ndarray = field(default_factory=lambda: np.zeros(2))
    foot_yaw_rate: np.ndarray = field(default_factory=lambda: np.zeros(2))
    foot_pitch: np.ndarray = field(default_factory=lambda: np.zeros(2))
    gait: int = 0

    @staticmethod
    def hold(state, com_height: float | None = None) -> "WbcReferences":
        """Double-stance references that hold the current posture: CoM over the feet midpoint (at the current CoM
        height unless ``com_height`` [m] above the feet is given), torso level at its current heading, feet where
        they are. ``state`` is an :class:`bruce.control.estimator.EstimatorOutput`."""
        r = WbcReferences()
        mid = state.p_wm.mean(axis=0)
        r.p_com[:2] = mid[:2]
        r.p_com[2] = state.p_com[2] if com_height is None else mid[2] + com_height
        r.R_torso[:] = rot_z(yaw_of(state.R_wb))
        r.p_ankle[:] = state.p_wa
        for i in range(2):
            r.foot_yaw[i] = yaw_of(state.R_wf[i])
        return r
