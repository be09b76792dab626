"""DH joint space <-> actuator (BEAR motor) space, both legs (dissertation eqs. 2.114-2.119).

Per leg, the actuators are coupled: a differential at the hip (motors 2 and 3 drive hip roll and pitch together) and
a linkage at the knee/ankle (the ankle angle is the sum of the knee and ankle motor angles). With motor angles
``phi`` [rad] (BEAR output angle, as read from and written to the BEAR) and DH angles ``theta``:

    theta = V phi + c,      c = [0, pi/2, 0, 0, 0]                       (2.114 right, 2.115 left)
    thetadot = V phidot                                                  (2.116, 2.117)
    kappa = V^T tau                                                      (2.118, 2.119; power: tau.thetadot = kappa.phidot)

with ``kappa`` the actuator output torques and ``tau`` the DH joint torques [N m]. ``V`` is the same for both legs at
the hip and differs at the knee and ankle (the two legs' knee/ankle actuators face each other):

    right: theta4 = -phi4, theta5 = phi4 + phi5;      left: theta4 = phi4, theta5 = -phi4 - phi5.

Cross-check against ``bruce-robot-data.md`` section 3 (vendor ``run_bear.py`` maps): identical for position, velocity
and torque (its currents ``i = kappa / Kt``). The dissertation's printed inverse of 2.114/2.115 reads
``phi2 = -theta1 + theta3 + pi/2``; the correct inverse (and the vendor's) is ``phi2 = -theta2 + theta3 + pi/2``
(a typo in the text; :func:`actuator_from_joint` inverts the forward map exactly).

The motor-side current for a torque is ``i = kappa / Kt`` (``actuators.torque_constant``, N m/A at the output).
Numba kernels work on both legs at once (10-vectors, right leg first) and write into the caller's arrays.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from bruce.config import RobotConfig
from bruce.model.kinematics import leg_index

_V_RIGHT = np.array([[-1.0, 0.0, 0.0, 0.0, 0.0],
                     [0.0, -0.5, -0.5, 0.0, 0.0],
                     [0.0, 0.5, -0.5, 0.0, 0.0],
                     [0.0, 0.0, 0.0, -1.0, 0.0],
                     [0.0, 0.0, 0.0, 1.0, 1.0]])
_V_LEFT = np.array([[-1.0, 0.0, 0.0, 0.0, 0.0],
                    [0.0, -0.5, -0.5, 0.0, 0.0],
                    [0.0, 0.5, -0.5, 0.0, 0.0],
                    [0.0, 0.0, 0.0, 1.0, 0.0],
                    [0.0, 0.0, 0.0, -1.0, -1.0]])
_OFFSET = np.array([0.0, np.pi / 2, 0.0, 0.0, 0.0])


def velocity_map(leg: str) -> np.ndarray:
    """``V`` (5x5) with ``thetadot = V phidot`` (eq. 2.116 right, 2.117 left). A new array."""
    return (_V_RIGHT if leg_index(leg) == 0 else _V_LEFT).copy()


def torque_map(leg: str) -> np.ndarray:
    """``V^T`` (5x5) with ``kappa = V^T tau`` (actuator torques from joint torques, eq. 2.118/2.119). A new array."""
    return velocity_map(leg).T.copy()


def position_offset() -> np.ndarray:
    """``c`` of ``theta = V phi + c`` (the hip roll's pi/2; eq. 2.114/2.115)."""
    return _OFFSET.copy()


# --- kernels on both legs (10-vectors, right leg first) ---------------------------------------------------------

@njit(cache=True)
def joint_from_actuator_pos(phi, theta):
    """DH angles ``theta`` (10) from motor angles ``phi`` (10), eqs. 2.114/2.115."""
    for k in range(2):
        o = 5 * k
        sg = -1.0 if k == 0 else 1.0
        theta[o] = -phi[o]
        theta[o + 1] = -0.5 * (phi[o + 1] + phi[o + 2]) + 0.5 * np.pi
        theta[o + 2] = 0.5 * (phi[o + 1] - phi[o + 2])
        theta[o + 3] = sg * phi[o + 3]
        theta[o + 4] = -sg * (phi[o + 3] + phi[o + 4])


@njit(cache=True)
def actuator_from_joint_pos(theta, phi):
    """Motor angles ``phi`` (10) from DH angles ``theta`` (10): the exact inverse of :func:`joint_from_actuator_pos`."""
    for k in range(2):
        o = 5 * k
        sg = -1.0 if k == 0 else 1.0
        phi[o] = -theta[o]
        phi[o + 1] = -theta[o + 1] + theta[o + 2] + 0.5 * np.pi
        phi[o + 2] = -theta[o + 1] - theta[o + 2] + 0.5 * np.pi
        phi[o + 3] = sg * theta[o + 3]
        phi[o + 4] = -sg * theta[o + 4] - phi[o + 3]


@njit(cache=True)
def joint_from_actuator_vel(phidot, thetadot):
    """``thetadot = V phidot`` (10), eqs. 2.116/2.117."""
    for k in range(2):
        o = 5 * k
        sg = -1.0 if k == 0 else 1.0
        thetadot[o] = -phidot[o]
        thetadot[o + 1] = -0.5 * (phidot[o + 1] + phidot[o + 2])
        thetadot[o + 2] = 0.5 * (phidot[o + 1] - phidot[o + 2])
        thetadot[o + 3] = sg * phidot[o + 3]
        thetadot[o + 4] = -sg * (phidot[o + 3] + phidot[o + 4])


@njit(cache=True)
def actuator_from_joint_vel(thetadot, phidot):
    """``phidot = V^-1 thetadot`` (10)."""
    for k in range(2):
        o = 5 * k
        sg = -1.0 if k == 0 else 1.0
        phidot[o] = -thetadot[o]
        phidot[o + 1] = -thetadot[o + 1] + thetadot[o + 2]
        phidot[o + 2] = -thetadot[o + 1] - thetadot[o + 2]
        phidot[o + 3] = sg * thetadot[o + 3]
        phidot[o + 4] = -sg * thetadot[o + 4] - phidot[o + 3]


@njit(cache=True)
def actuator_from_joint_torque(tau, kappa):
    """Actuator torques ``kappa = V^T tau`` (10) from DH joint torques, eqs. 2.118/2.119."""
    for k in range(2):
        o = 5 * k
        sg = -1.0 if k == 0 else 1.0
        kappa[o] = -tau[o]
        kappa[o + 1] = -0.5 * tau[o + 1] + 0.5 * tau[o + 2]
        kappa[o + 2] = -0.5 * tau[o + 1] - 0.5 * tau[o + 2]
        kappa[o + 3] = sg * (tau[o + 3] - tau[o + 4])
        kappa[o + 4] = -sg * tau[o + 4]


@njit(cache=True)
def joint_from_actuator_torque(kappa, tau):
    """DH joint torques ``tau = V^-T kappa`` (10) from actuator torques (the exact inverse)."""
    for k in range(2):
        o = 5 * k
        sg = -1.0 if k == 0 else 1.0
        tau[o] = -kappa[o]
        tau[o + 1] = -kappa[o + 1] - kappa[o + 2]
        tau[o + 2] = kappa[o + 1] - kappa[o + 2]
        tau[o + 4] = -sg * kappa[o + 4]
        tau[o + 3] = sg * kappa[o + 3] + tau[o + 4]


# --- convenience, one leg ------------------------------------------------------------------------------------------

def _both(leg: str, x5) -> tuple[np.ndarray, int]:
    x = np.zeros(10)
    o = 5 * leg_index(leg)
    x[o:o + 5] = np.asarray(x5, dtype=float)
    return x, o


def actuator_from_joint(leg: str, theta) -> np.ndarray:
    """Motor angles (5) of one leg from its DH angles (5)."""
    x, o = _both(leg, theta)
    if o == 0:
        x[5:] = x[:5]          # any valid other-leg input; only leg ``o`` is returned
    out = np.empty(10)
    actuator_from_joint_pos(x, out)
    return out[o:o + 5]


def joint_from_actuator(leg: str, phi) -> np.ndarray:
    """DH angles (5) of one leg from its motor angles (5)."""
    x, o = _both(leg, phi)
    out = np.empty(10)
    joint_from_actuator_pos(x, out)
    return out[o:o + 5]


def current_from_actuator_torque(kappa, robot: RobotConfig) -> np.ndarray:
    """BEAR q-axis currents [A] for actuator torques ``kappa`` [N m]: ``i = kappa / Kt`` (not clamped)."""
    return np.asarray(kappa, dtype=float) / robot.actuators.torque_constant


def joint_space_rotor_inertia(leg: str, rotor_inertia: float) -> np.ndarray:
    """Reflected rotor inertia seen in DH joint space, ``V^-T (I_m 1) V^-1`` (5x5) [kg m^2], for a rotor inertia
    ``I_m`` at each actuator output. Diagonal at the hip (1, 2, 2 I_m), coupled at the knee/ankle
    ([[2, 1], [1, 1]] I_m for both legs): the config's diagonal ``joint_armature`` drops the off-diagonal term."""
    Vi = np.linalg.inv(velocity_map(leg))
    return rotor_inertia * Vi.T @ Vi
