"""Reduced-order models in closed form: the LIP in stance and the ballistic model (BM) in flight.

Dissertation section 3.2 (eqs 3.15-3.41) and the gait prediction of section 3.3.1 (eqs 3.44-3.50).
Horizontal motion only: every vector is a 2-vector ``[x, y]`` in one fixed frame (world or heading), SI units.
``c`` CoM position, ``cd`` CoM velocity, ``p`` CoP (stance foot), ``xi = c + cd / omega`` the DCM (3.19),
``r = c - p`` the CoM offset (3.27), ``b = xi - p`` the DCM offset (3.32). Times are measured from the start of the
phase. An optional constant external force ``f`` [N] on a mass ``m`` [kg] is exact in closed form: in stance it shifts
the CoP by ``-f / (m omega^2)``; in flight it is a constant acceleration ``f / m``.
"""

from __future__ import annotations

import math

import numpy as np


def lip_step(c: np.ndarray, cd: np.ndarray, p: np.ndarray, omega: float, t: float,
             accel: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """CoM state after ``t`` seconds of stance on CoP ``p`` (eqs 3.23-3.24).

    ``accel`` is an extra constant horizontal acceleration ``f / m`` (a push); ``None`` for none.
    """
    pe = p if accel is None else p - np.asarray(accel) / (omega * omega)
    r0 = c - pe
    ch, sh = math.cosh(omega * t), math.sinh(omega * t)
    return ch * r0 + (sh / omega) * cd + pe, omega * sh * r0 + ch * cd


def flight_step(c: np.ndarray, cd: np.ndarray, t: float,
                accel: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """CoM state after ``t`` seconds of flight (eqs 3.36-3.37), with an optional constant acceleration."""
    if accel is None:
        return c + t * cd, cd.copy()
    a = np.asarray(accel)
    return c + t * cd + 0.5 * t * t * a, cd + t * a


def dcm(c: np.ndarray, cd: np.ndarray, omega: float) -> np.ndarray:
    """The DCM ``xi = c + cd / omega`` (3.19)."""
    return c + cd / omega


def dcm_stance(xi0: np.ndarray, p: np.ndarray, omega: float, t: float) -> np.ndarray:
    """DCM after ``t`` seconds of stance: ``xi = exp(omega t) b0 + p`` (3.30)."""
    return math.exp(omega * t) * (xi0 - p) + p


def dcm_flight(xi_ts: np.ndarray, cd_ts: np.ndarray, t: float) -> np.ndarray:
    """DCM ``t`` seconds into the flight phase (3.40): it moves with the CoM velocity."""
    return xi_ts + t * cd_ts


def cycle_end(c0: np.ndarray, cd0: np.ndarray, p0: np.ndarray, omega: float, T_s: float,
              T_f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """CoM position, velocity and DCM at the end of one gait cycle (stance ``T_s`` then flight ``T_f``; 3.28-3.41)."""
    c, cd = lip_step(c0, cd0, p0, omega, T_s)
    c, cd = flight_step(c, cd, T_f)
    return c, cd, dcm(c, cd, omega)


def predict_stance(tau: float, xi: np.ndarray, c: np.ndarray, cd: np.ndarray, p: np.ndarray, omega: float,
                   T_s: float, T_f: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Gait prediction during stance (3.45-3.47): ``(xi_1, c_1, cd_1)`` at the next touchdown.

    ``tau`` [s] is the time since the stance began; ``T_s`` the (planned) stance duration; ``T_f`` the flight duration.
    """
    rem = T_s - tau
    r = c - p
    ch, sh = math.cosh(omega * rem), math.sinh(omega * rem)
    cd1 = omega * sh * r + ch * cd
    c1 = ch * r + sh / omega * cd + p + T_f * cd1
    xi1 = math.exp(omega * rem) * (xi - p) + p + T_f * cd1
    return xi1, c1, cd1


def predict_flight(tau: float, xi: np.ndarray, cd: np.ndarray, T_f: float) -> np.ndarray:
    """Gait prediction during flight (3.44): the DCM at touchdown, ``tau`` seconds after lift-off."""
    return xi + (T_f - tau) * cd


def predict_cycles(xi1: np.ndarray, c1: np.ndarray, cd1: np.ndarray, footholds: np.ndarray, omega: float,
                   T_s: float, T_f: float) -> np.ndarray:
    """Predict the DCM at the start of the following cycles (3.48-3.50) for given footholds ``p_1..p_{N-1}``.

    Returns an ``(len(footholds) + 1, 2)`` array ``[xi_1, xi_2, ...]``.
    """
    out = [np.asarray(xi1, float)]
    c, cd = np.asarray(c1, float), np.asarray(cd1, float)
    ch, sh, eta = math.cosh(omega * T_s), math.sinh(omega * T_s), math.exp(omega * T_s)
    for p in np.asarray(footholds, float):
        b = out[-1] - p
        r = c - p
        cd_next = omega * sh * r + ch * cd                       # (3.48)
        c = ch * r + sh / omega * cd + p + T_f * cd_next          # (3.49)
        out.append(eta * b + p + T_f * cd_next)                   # (3.50)
        cd = cd_next
    return np.array(out)
