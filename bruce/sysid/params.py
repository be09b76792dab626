"""The 10 inertial parameters of a rigid body and its pseudo-inertia matrix.

Parameter vector (pinocchio's ``Inertia.toDynamicParameters`` order), all in the body's own (DH link) frame:
``pi = [m, h_x, h_y, h_z, I_xx, I_xy, I_yy, I_xz, I_yz, I_zz]`` with mass ``m`` [kg], first moment ``h = m c``
[kg m] and the inertia tensor ``I_o`` about the FRAME ORIGIN [kg m^2] (not about the COM).

Pseudo-inertia (Wensing, Kim, Slotine 2017): ``J = [[S, h], [h^T, m]]`` with ``S = tr(I_o)/2 * 1 - I_o`` the second
moment of the mass distribution. The body is physically consistent iff ``J`` is positive (semi)definite; the log-det
divergence between pseudo-inertias is the regularizer of :mod:`bruce.sysid.fit`.
"""

from __future__ import annotations

import numpy as np

from bruce.config import LINK_NAMES, LinkInertia, RobotConfig
from bruce.enums import LEGS

N_PARAMS = 10
BODY_NAMES: tuple[str, ...] = ("body",) + tuple(f"{n}_{leg}" for leg in LEGS for n in LINK_NAMES)
"""Bodies in pinocchio joint order (joint 1 = free flyer carries the torso ``body``), 11 bodies."""


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def link_to_params(li: LinkInertia) -> np.ndarray:
    """10-vector of a :class:`LinkInertia` (COM inertia) -> origin-referenced parameters."""
    m = float(li.mass)
    c = np.asarray(li.com, float)
    I_o = np.asarray(li.inertia, float) + m * (skew(c).T @ skew(c))
    return np.array([m, *(m * c), I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2], I_o[2, 2]])


def inertia_origin(p: np.ndarray) -> np.ndarray:
    """3x3 inertia about the frame origin from a 10-vector."""
    return np.array([[p[4], p[5], p[7]], [p[5], p[6], p[8]], [p[7], p[8], p[9]]])


def params_to_link(p: np.ndarray) -> LinkInertia:
    """Origin-referenced 10-vector -> :class:`LinkInertia` (COM and inertia about the COM). Needs ``m > 0``
    (a zero-mass vector gives a zero body)."""
    m = float(p[0])
    if m <= 0:
        return LinkInertia(0.0, np.zeros(3), np.zeros((3, 3)))
    c = np.asarray(p[1:4], float) / m
    I_c = inertia_origin(p) - m * (skew(c).T @ skew(c))
    return LinkInertia(m, c, 0.5 * (I_c + I_c.T))


def pseudo_inertia(p: np.ndarray) -> np.ndarray:
    """4x4 pseudo-inertia ``J`` of a 10-vector."""
    I_o = inertia_origin(p)
    S = 0.5 * np.trace(I_o) * np.eye(3) - I_o
    J = np.zeros((4, 4))
    J[:3, :3] = S
    J[:3, 3] = J[3, :3] = p[1:4]
    J[3, 3] = p[0]
    return J


def params_from_pseudo(J: np.ndarray) -> np.ndarray:
    """Inverse of :func:`pseudo_inertia`."""
    S = 0.5 * (J[:3, :3] + J[:3, :3].T)
    I_o = np.trace(S) * np.eye(3) - S
    return np.array([J[3, 3], J[0, 3], J[1, 3], J[2, 3], I_o[0, 0], I_o[0, 1], I_o[1, 1], I_o[0, 2], I_o[1, 2],
                     I_o[2, 2]])


def robot_bodies(robot: RobotConfig) -> dict[str, LinkInertia]:
    """The 11 bodies of ``robot`` by name, in :data:`BODY_NAMES` order."""
    return {n: (robot.body if n == "body" else robot.links[n]) for n in BODY_NAMES}


def robot_params(robot: RobotConfig) -> np.ndarray:
    """Stacked 110-vector of all bodies (pinocchio regressor column order)."""
    return np.concatenate([link_to_params(li) for li in robot_bodies(robot).values()])


def is_consistent(p: np.ndarray, tol: float = 0.0) -> bool:
    """True if the body has ``m > 0`` and a positive semidefinite pseudo-inertia (eigenvalues >= -tol)."""
    return bool(p[0] > 0 and np.min(np.linalg.eigvalsh(pseudo_inertia(p))) >= -tol)
