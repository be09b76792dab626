"""Viability: M-step and infinite-step capturability bounds of the initial DCM offset (dissertation 3.74-3.92) and the
DCM viability kernel of figure 3.5.

Robot (heading) frame, SI units. ``eta = exp(omega T_s_min)``; with fixed timing pass the nominal ``T_s`` instead.
Step limits (eq. 3.96): ``Lx = (min, max)`` for every step, ``Ly_left = (min, max)`` for the step from a LEFT stance foot
to the next (right) foot and ``Ly_right`` for the step from a RIGHT stance foot. The bound of a ``leg`` cycle applies
to ``b = xi - p`` at the start of a cycle standing on ``leg``.

Step counting. Here ``M`` is the number of steps. Longitudinally every step has the same limits and (3.77) gives
``g_M = (g_{M-1} + Lx_max) / eta`` with ``g_0 = 0``, i.e. (3.78) ``g_M = Lx_max (1 - eta^-M) / (eta - 1)``.
Laterally the limits alternate with the stance leg, so the one-step recursion is
``g^s_M = (g^{s'}_{M-1} + L^s) / eta`` (``s'`` the other leg); two of its steps are the dissertation's two-cycle
recursion (3.84), whose index ``M`` therefore counts PAIRS of steps: the dissertation's gamma_{y,M} is ``2M`` steps
here (odd M adds one single step in front).

Index slip. The printed limit (3.92) ``b^l_min = (eta L^r_min + L^l_min)/(eta^2 - 1)`` does not follow from its own
closed form (3.91) ``(eta L^l_min + L^r_min)(1 - eta^-2M)/(eta^2 - 1)`` nor from the recursion (the first step of a
left cycle is taken from the LEFT foot, so ``L^l`` carries the factor ``eta``). The correct limit, used here, is
``b^l_min = (eta L^l_min + L^r_min) / (eta^2 - 1)``. (3.78)-(3.80), (3.85)-(3.91) agree with their recursions;
``tests/test_dcm_viability.py`` checks every closed form against the recursion.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

KEYS = ("x_max", "x_min", "y_max_left", "y_min_left", "y_max_right", "y_min_right")


def _eta(omega: float, T_s: float) -> float:
    if not (omega > 0 and T_s > 0):
        raise ValueError(f"viability bounds need omega > 0 and T_s > 0 (got {omega}, {T_s})")
    return math.exp(omega * T_s)


def gamma_x(L: float, eta: float, M: float) -> float:
    """Longitudinal M-step bound (3.78); ``M = inf`` gives (3.79)/(3.80). ``L`` is ``Lx_max`` or ``Lx_min``."""
    frac = 1.0 if math.isinf(M) else 1.0 - eta ** (-M)
    return L * frac / (eta - 1.0)


def gamma_y(L_own: float, L_other: float, eta: float, M: float) -> float:
    """Lateral M-step bound of a cycle whose first step has limit ``L_own`` (its own stance leg) and second
    ``L_other``: (3.85)-(3.92) with the corrected (3.92). ``M`` counts single steps (see module docstring)."""
    if math.isinf(M):
        return (eta * L_own + L_other) / (eta * eta - 1.0)
    M = int(M)
    if M % 2 == 0:
        K = M // 2
        return (eta * L_own + L_other) * (1.0 - eta ** (-2 * K)) / (eta * eta - 1.0)
    # odd: one step from the own leg, then an even (M-1)-step bound of the other leg
    return (gamma_y(L_other, L_own, eta, M - 1) + L_own) / eta


def capture_bounds(omega: float, T_s: float, Lx: Sequence[float], Ly_left: Sequence[float],
                   Ly_right: Sequence[float], steps: float = math.inf) -> dict[str, float]:
    """Closed-form capturability bounds ``{x_max, x_min, y_max_left, y_min_left, y_max_right, y_min_right}``.

    ``steps`` is M (a positive integer) or ``math.inf``.
    """
    eta = _eta(omega, T_s)
    if not (math.isinf(steps) or (steps >= 0 and float(steps).is_integer())):
        raise ValueError(f"steps must be a non-negative integer or inf, got {steps}")
    return {
        "x_max": gamma_x(Lx[1], eta, steps),
        "x_min": gamma_x(Lx[0], eta, steps),
        "y_max_left": gamma_y(Ly_left[1], Ly_right[1], eta, steps),
        "y_min_left": gamma_y(Ly_left[0], Ly_right[0], eta, steps),
        "y_max_right": gamma_y(Ly_right[1], Ly_left[1], eta, steps),
        "y_min_right": gamma_y(Ly_right[0], Ly_left[0], eta, steps),
    }


def capture_bounds_recursive(omega: float, T_s: float, Lx: Sequence[float], Ly_left: Sequence[float],
                             Ly_right: Sequence[float], steps: int) -> dict[str, float]:
    """The same bounds from the one-step recursions (3.77), (3.84) with ``gamma_0 = 0`` (reference for the tests)."""
    eta = _eta(omega, T_s)
    gx = [0.0, 0.0]                               # [max, min]
    gl = [0.0, 0.0]
    gr = [0.0, 0.0]
    for _ in range(int(steps)):
        gx = [(gx[0] + Lx[1]) / eta, (gx[1] + Lx[0]) / eta]
        gl, gr = ([(gr[0] + Ly_left[1]) / eta, (gr[1] + Ly_left[0]) / eta],
                  [(gl[0] + Ly_right[1]) / eta, (gl[1] + Ly_right[0]) / eta])
    return {"x_max": gx[0], "x_min": gx[1], "y_max_left": gl[0], "y_min_left": gl[1], "y_max_right": gr[0],
            "y_min_right": gr[1]}


def offset_box(bounds: dict[str, float], leg: str) -> tuple[np.ndarray, np.ndarray]:
    """``(lo, hi)`` of the DCM offset of a ``leg`` cycle (``"l"``/``"r"``) from a bounds dictionary."""
    side = "left" if leg == "l" else "right"
    return (np.array([bounds["x_min"], bounds[f"y_min_{side}"]]),
            np.array([bounds["x_max"], bounds[f"y_max_{side}"]]))


def viability_kernel(omega: float, T_s: float, leg: str, Lx: Sequence[float], Ly_left: Sequence[float],
                     Ly_right: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """DCM viability kernel of figure 3.5, relative to the current stance foot ``p_0`` of a ``leg`` cycle.

    Returns ``(lo, hi)`` (robot frame) such that the DCM at the next touchdown, minus ``p_0`` (minus the flight drift
    ``T_f cd`` when the footstep region travels with the robot in flight), must lie in ``[lo, hi]``: the next-footstep
    region ``[L_min, L_max]`` of the ``leg`` stance plus the infinite-step offset limits of the next (other-leg) cycle.
    """
    bounds = capture_bounds(omega, T_s, Lx, Ly_left, Ly_right, math.inf)
    other = "r" if leg == "l" else "l"
    blo, bhi = offset_box(bounds, other)
    Ly = Ly_left if leg == "l" else Ly_right
    return np.array([Lx[0], Ly[0]]) + blo, np.array([Lx[1], Ly[1]]) + bhi
