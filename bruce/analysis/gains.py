"""Generalized balance gains of a tree mechanism on a passive contact (DeHart, Gorbet & Kulic, eqs. 1-17, Table I).

The input is the *augmented* joint-space inertia matrix ``H'`` of eq. (2), ordered ``[0 | p | a]``:

- ``0``: ``n0`` virtual immobile prismatic joints at the contact (3 in 3D: world x, y, z; 2 in 2D: x, y),
  so that the virtual impulse is ``iota_0 = m * dc`` and ``H_0a = m * dc/dq_a``;
- ``p``: the passive rotational joints at the contact (3 for a spherical contact, 1 in 2D). Any invertible
  parameterisation of the passive velocities gives the same gains (they enter only through the Schur
  complement of eq. 6);
- ``a``: the ``n_a`` actuated joints (their order is the order of the gain matrices' columns).

``c`` is the vector from the contact point to the COM [m], world frame, z up (2D: x horizontal, y up, c_z = 0).

Gain matrices (columns: actuated joints) with their units for a unit input:

============  =====================================================  ======  ==============
name          definition                                             rows    units
============  =====================================================  ======  ==============
``va``        linear velocity gain  ``Hbar_0a / m``                   x, y    m per (rad/s)
``wa``        angular velocity gain ``[c x] Hbar_0a / (m c^2)``       x, y    1
``ma``        linear momentum gain  ``Hbar_0a Hbar_aa^-1``            x, y    1/m
``oa``        angular momentum gain ``[c x] Hbar_0a Hbar_aa^-1``      x, y    1
============  =====================================================  ======  ==============

(3D: rows are world x and y; the vertical components are dropped, see :func:`horizontal_gains`.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GAIN_NAMES = ("va", "wa", "ma", "oa")
"""Linear velocity, angular velocity, linear momentum, angular momentum gains."""

PINV_RTOL = 1e-9
"""Relative eigenvalue threshold below which ``Hbar_aa`` is treated as singular and pseudo-inverted."""


def skew(c: np.ndarray) -> np.ndarray:
    """The 3x3 matrix ``[c x]`` with ``[c x] v = c x v``."""
    return np.array([[0.0, -c[2], c[1]], [c[2], 0.0, -c[0]], [-c[1], c[0], 0.0]])


def hbar(H: np.ndarray, p: np.ndarray | slice, rows: np.ndarray | slice, cols: np.ndarray | slice) -> np.ndarray:
    """Eq. (6): ``Hbar_{rows,cols} = H_{rows,cols} - H_{rows,p} H_pp^-1 H_{p,cols}``."""
    Hpp = H[p][:, p]
    return H[rows][:, cols] - H[rows][:, p] @ np.linalg.solve(Hpp, H[p][:, cols])


@dataclass(frozen=True)
class GainBasis:
    """Everything the gains of one pose need: ``Hbar_0a`` (3 x n_a; 2D models padded with a zero z row),
    ``Hbar_aa`` (n_a x n_a), its (pseudo-)inverse, the total mass ``m`` [kg] and ``c`` (3,) [m].

    ``singular`` is True when ``Hbar_aa`` was rank-deficient and ``Hbar_aa_inv`` is the Moore-Penrose
    pseudo-inverse (eigenvalues below ``PINV_RTOL * max`` dropped).
    """

    Hbar_0a: np.ndarray
    Hbar_aa: np.ndarray
    Hbar_aa_inv: np.ndarray
    m: float
    c: np.ndarray
    singular: bool
    planar: bool

    @property
    def n_a(self) -> int:
        return self.Hbar_aa.shape[0]


def sym_inverse(A: np.ndarray, rtol: float = PINV_RTOL) -> tuple[np.ndarray, bool]:
    """Inverse of a symmetric positive semi-definite matrix, or its pseudo-inverse if it is (numerically)
    singular. Returns ``(inverse, singular)``."""
    w, V = np.linalg.eigh(0.5 * (A + A.T))
    keep = w > rtol * max(float(w[-1]), 0.0)
    singular = not bool(keep.all())
    winv = np.where(keep, 1.0 / np.where(keep, w, 1.0), 0.0)
    return (V * winv) @ V.T, singular


def gain_basis(H_aug: np.ndarray, c: np.ndarray, m: float, n0: int = 3, n_p: int = 3) -> GainBasis:
    """Build the H-bar blocks (eq. 6) from the augmented inertia ``H_aug`` ordered ``[0 (n0) | p (n_p) | a]``.

    ``n0 = 3, n_p = 3`` is a 3D spherical contact; ``n0 = 2, n_p = 1`` a planar point contact (c is then
    ``(c_x, c_y)`` or ``(c_x, c_y, 0)`` with y up).
    """
    H = np.asarray(H_aug, dtype=float)
    n = H.shape[0]
    if H.shape != (n, n) or n <= n0 + n_p:
        raise ValueError(f"H_aug must be square with more than n0 + n_p = {n0 + n_p} rows, got {H.shape}")
    zero, p, a = np.arange(n0), np.arange(n0, n0 + n_p), np.arange(n0 + n_p, n)
    H0a = hbar(H, p, zero, a)
    Haa = hbar(H, p, a, a)
    c3 = np.zeros(3)
    c3[: len(c)] = c
    H0a3 = np.zeros((3, len(a)))
    H0a3[:n0] = H0a
    inv, singular = sym_inverse(Haa)
    return GainBasis(H0a3, Haa, inv, float(m), c3, singular, planar=(n0 == 2))


def spatial_velocity_gain(b: GainBasis) -> np.ndarray:
    """Eq. (15): ``G_ha(dq_a) = [-[c x]; I] Hbar_0a`` (6 x n_a), rows ``[k_C (3); l (3)]``."""
    return np.vstack([-skew(b.c) @ b.Hbar_0a, b.Hbar_0a])


# Table I: name -> (k_G as a function of (m, c^2), rows of I_6 selected (3D), rows (2D), momentum?)
TABLE_I: dict[str, tuple] = {
    "spatial_velocity": (lambda m, c2: 1.0, (0, 1, 2, 3, 4, 5), (0, 1, 2, 3, 4, 5), False),
    "angular_velocity": (lambda m, c2: -1.0 / (m * c2), (0, 1, 2), (2,), False),
    "linear_velocity": (lambda m, c2: 1.0 / m, (3, 4), (3,), False),
    "spatial_momentum": (lambda m, c2: 1.0, (0, 1, 2, 3, 4, 5), (0, 1, 2, 3, 4, 5), True),
    "angular_momentum": (lambda m, c2: -1.0, (0, 1, 2), (2,), True),
    "linear_momentum": (lambda m, c2: 1.0, (3, 4), (3,), True),
}
"""Table I of the paper: scaling ``k_G``, selection ``I_G`` (rows e_i of I_6, 0-based) in 3D and 2D, and whether
``S_a = Hbar_aa`` (momentum gains) or ``S_a = I`` (velocity gains)."""


def generalized_gain(b: GainBasis, S_G: np.ndarray, S_a_inv: np.ndarray | None = None) -> np.ndarray:
    """Eq. (17): ``G_a = S_G G_ha(dq_a) S_a^-1``. ``S_G`` is n_G x 6; ``S_a_inv`` defaults to the identity."""
    G = np.asarray(S_G, float) @ spatial_velocity_gain(b)
    return G if S_a_inv is None else G @ S_a_inv


def table_gain(b: GainBasis, name: str) -> np.ndarray:
    """A gain matrix of Table I by name (e.g. ``"linear_momentum"``), via the generalized gain (17).

    3D models give the full 3-row angular gains and 2-row linear gains; planar models (``b.planar``) the scalar
    gains of Table I's 2D rows as a 1 x n_a matrix.
    """
    kfun, rows3, rows2, momentum = TABLE_I[name]
    rows = rows2 if b.planar else rows3
    c2 = float(b.c @ b.c)
    S_G = kfun(b.m, c2) * np.eye(6)[list(rows)]
    return generalized_gain(b, S_G, b.Hbar_aa_inv if momentum else None)


def horizontal_gains(b: GainBasis) -> dict[str, np.ndarray]:
    """The four baseline horizontal gain matrices ``va, wa, ma, oa`` (2 x n_a each: world x and y rows; the
    angular gains without their vertical component). Planar models give 1 x n_a (the 2D scalar gains)."""
    out = {
        "va": table_gain(b, "linear_velocity"),
        "wa": table_gain(b, "angular_velocity"),
        "ma": table_gain(b, "linear_momentum"),
        "oa": table_gain(b, "angular_momentum"),
    }
    if not b.planar:
        out["wa"] = out["wa"][:2]
        out["oa"] = out["oa"][:2]
    return out


def momentum_from_velocity(G_velocity: np.ndarray, b: GainBasis, name: str) -> np.ndarray:
    """Eqs. (10)-(11): ``G_ma = m G_va Hbar_aa^-1`` and ``G_oa = m c^2 G_wa Hbar_aa^-1``."""
    if name == "va":
        return b.m * G_velocity @ b.Hbar_aa_inv
    if name == "wa":
        return b.m * float(b.c @ b.c) * G_velocity @ b.Hbar_aa_inv
    raise ValueError(f"name must be 'va' or 'wa', got {name!r}")
