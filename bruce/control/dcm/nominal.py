"""Nominal periodic gait pattern in closed form (dissertation section 3.3.2, eqs 3.51-3.73).

Everything here is in the robot (heading) frame: x forward, y left; SI units. Conventions of the dissertation:
a "left" cycle starts in left stance. ``L[leg]`` is the step from that cycle's stance foot to the next foothold
(3.42, 3.61-3.62), ``b[leg]`` the DCM offset ``xi - p`` at the start of the cycle (3.32), ``cd[leg]`` the CoM velocity
at the start of the cycle (3.53, 3.64). With the average velocity ``v`` and the cycle duration ``T = T_s + T_f``:

    L_y^l = T v_y - d_y,  L_y^r = T v_y + d_y           (3.61-3.62)
    L_x^l = T v_x - d_x,  L_x^r = T v_x + d_x           (longitudinal clearance d_x, section 4.5.1; d_x = 0 is 3.51)

and for both axes (3.58-3.59 and 3.69-3.72 are the d = 0 and the general case of the same solution)

    b^{l/r} = W / (eta - 1 + omega alpha T_f)  -/+  d / (eta + 1 + omega beta T_f)
    cd^{l}  = omega beta (eta b^r + b^l) / (eta - 1),   cd^{r} = omega beta (eta b^l + b^r) / (eta - 1)

with ``eta = exp(omega T_s)``, ``alpha = sinh(omega T_s) / (1 - 1/eta)`` (3.60), ``beta = sinh(omega T_s) / (1 + 1/eta)``
(3.73). For ``T_s -> 0`` (eta -> 1) the gait is undefined and :class:`ValueError` is raised.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

LEG_NAMES = {"l": "left", "r": "right"}


@dataclass(frozen=True)
class NominalGait:
    """Nominal gait lengths per cycle type (keys ``"l"``, ``"r"``), each a 2-vector ``[x, y]`` in the robot frame."""

    omega: float
    T_s: float
    T_f: float
    eta: float
    L: dict[str, np.ndarray]
    b: dict[str, np.ndarray]
    cd: dict[str, np.ndarray]

    def as_dict(self) -> dict[str, object]:
        """JSON-ready ``{"omega", "L", "b", "cdot"}`` with ``"left"``/``"right"`` keys (CLI ``bruce plan nominal``)."""
        def lr(d: dict[str, np.ndarray]) -> dict[str, list[float]]:
            return {LEG_NAMES[k]: [float(v) for v in d[k]] for k in ("l", "r")}

        return {"omega": self.omega, "T_s": self.T_s, "T_f": self.T_f, "L": lr(self.L), "b": lr(self.b),
                "cdot": lr(self.cd)}


def alpha(omega: float, T_s: float) -> float:
    """alpha_{T_s} = sinh(omega T_s) / (1 - exp(-omega T_s)) (3.60)."""
    return math.sinh(omega * T_s) / (1.0 - math.exp(-omega * T_s))


def beta(omega: float, T_s: float) -> float:
    """beta_{T_s} = sinh(omega T_s) / (1 + exp(-omega T_s)) (3.73)."""
    return math.sinh(omega * T_s) / (1.0 + math.exp(-omega * T_s))


def _axis(omega: float, T_s: float, T_f: float, W: float, d: float) -> tuple[float, float, float, float]:
    """``(b^l, b^r, cd^l, cd^r)`` on one axis for average displacement W per cycle and clearance d."""
    eta = math.exp(omega * T_s)
    a, bt = alpha(omega, T_s), beta(omega, T_s)
    mean = W / (eta - 1.0 + omega * a * T_f)
    half = d / (eta + 1.0 + omega * bt * T_f)
    bl, br = mean - half, mean + half
    cdl = omega * bt * (eta * br + bl) / (eta - 1.0)
    cdr = omega * bt * (eta * bl + br) / (eta - 1.0)
    return bl, br, cdl, cdr


def nominal_gait(omega: float, T_s: float, T_f: float, vx: float, vy: float, d_y: float,
                 d_x: float = 0.0) -> NominalGait:
    """The nominal gait for average CoM velocity ``(vx, vy)`` [m/s] in the robot frame (eqs 3.51-3.73)."""
    if not (omega > 0 and T_s > 0 and T_f >= 0):
        raise ValueError(f"nominal gait needs omega > 0, T_s > 0, T_f >= 0 (got {omega}, {T_s}, {T_f})")
    T = T_s + T_f
    Wx, Wy = T * vx, T * vy
    bxl, bxr, cxl, cxr = _axis(omega, T_s, T_f, Wx, d_x)
    byl, byr, cyl, cyr = _axis(omega, T_s, T_f, Wy, d_y)
    return NominalGait(
        omega=omega, T_s=T_s, T_f=T_f, eta=math.exp(omega * T_s),
        L={"l": np.array([Wx - d_x, Wy - d_y]), "r": np.array([Wx + d_x, Wy + d_y])},
        b={"l": np.array([bxl, byl]), "r": np.array([bxr, byr])},
        cd={"l": np.array([cxl, cyl]), "r": np.array([cxr, cyr])},
    )


def nominal_state(gait: NominalGait, leg: str, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """CoM position and velocity at the start of a nominal ``leg`` cycle whose stance foot is ``p`` (robot frame)."""
    xi = np.asarray(p, float) + gait.b[leg]
    cd = gait.cd[leg].copy()
    return xi - cd / gait.omega, cd
