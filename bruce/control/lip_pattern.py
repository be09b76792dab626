"""Open-loop LIP walking pattern generator (dissertation section 2.3.3, eqs 2.152-2.165).

World frame, xy only, SI units. Given per-step body changes ``(dx_k, dy_k, dpsi_k)`` in the body frame, the body
references follow (2.152)-(2.153), the footholds (2.154)-(2.155) sit ``d/2`` either side of the body reference, and
the CoP of step k is the left foot for odd k and the right foot for even k (2.156: the right leg swings first). The
CoM state ``x = [c_x, c_y, cd_x, cd_y]`` evolves per step through a single-stance LIP phase of ``T_s`` on the CoP then
a double-stance phase of ``T_d`` at constant velocity (2.157-2.160); extra double-stance phases (LIP on the CoPs
``u_0``, ``u_N`` for ``T_d``, 2.161-2.162) before the first and after the last step bring the CoM from rest at the first
body reference to rest at the last one. The linear system (2.163) is solved for ``x_1..x_N, u_0, u_N``.

Two printing slips are corrected here: the transition of one step is ``A_T = Phi_{T_d} A_{T_s}``,
``B_T = Phi_{T_d} B_{T_s}`` (2.164-2.165 print ``Phi_{T_s}``, inconsistent with 2.157), and with y pointing left the
RIGHT foot is at ``-d/2`` (2.154-2.155 print ``+d/2`` for the right foot).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class LipPattern:
    """Result: body references ``(N, 3)`` ``[x, y, psi]``, footholds ``(N, 2)`` per leg, CoPs ``u_ref (N, 2)``, the CoM
    states ``x (N + 2, 4)`` at the step boundaries ``[x_0, x_1, .., x_N, x_{N+1}]``, and the double-stance CoPs ``u0``,
    ``uN``."""

    body: np.ndarray
    foot_r: np.ndarray
    foot_l: np.ndarray
    u_ref: np.ndarray
    x: np.ndarray
    u0: np.ndarray
    uN: np.ndarray
    omega: float
    T_s: float
    T_d: float

    def sample(self, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """CoM trajectory ``(t, x(t))`` sampled every ``dt`` over the whole pattern (closed-form LIP/constant velocity)."""
        segs: list[tuple[float, np.ndarray | None, str]] = [(self.T_d, self.u0, "lip")]
        N = self.u_ref.shape[0]
        for k in range(N - 1):
            segs += [(self.T_s, self.u_ref[k], "lip"), (self.T_d, None, "ds")]
        segs += [(self.T_d, self.uN, "lip")]
        ts, xs = [], []
        t0 = 0.0
        x = self.x[0].copy()
        for dur, u, _kind in segs:           # u is None exactly in the "ds" phases
            n = max(int(round(dur / dt)), 1)
            for i in range(n):
                s = dur * i / n
                ts.append(t0 + s)
                xs.append(_lip(x, u, self.omega, s) if u is not None else _ds(x, s))
            x = _lip(x, u, self.omega, dur) if u is not None else _ds(x, dur)
            t0 += dur
        ts.append(t0)
        xs.append(x)
        return np.array(ts), np.array(xs)


def _A(omega: float, T: float) -> np.ndarray:
    ch, sh = math.cosh(omega * T), math.sinh(omega * T)
    return np.array([[ch, 0, sh / omega, 0], [0, ch, 0, sh / omega], [omega * sh, 0, ch, 0], [0, omega * sh, 0, ch]])


def _B(omega: float, T: float) -> np.ndarray:
    ch, sh = math.cosh(omega * T), math.sinh(omega * T)
    return np.array([[1 - ch, 0], [0, 1 - ch], [-omega * sh, 0], [0, -omega * sh]])


def _Phi(T: float) -> np.ndarray:
    return np.array([[1, 0, T, 0], [0, 1, 0, T], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _lip(x: np.ndarray, u: np.ndarray, omega: float, t: float) -> np.ndarray:
    return _A(omega, t) @ x + _B(omega, t) @ u


def _ds(x: np.ndarray, t: float) -> np.ndarray:
    return _Phi(t) @ x


def lip_pattern(steps: np.ndarray, d: float, omega: float, T_s: float, T_d: float) -> LipPattern:
    """Solve the pattern for ``steps`` = ``(N - 1, 3)`` body changes ``[dx, dy, dpsi]`` (body frame), giving ``N`` body
    references (the first at the origin with zero yaw); ``d`` is the lateral foot distance [m]."""
    steps = np.asarray(steps, float).reshape(-1, 3)
    if not (omega > 0 and T_s > 0 and T_d > 0 and d >= 0):
        raise ValueError("lip_pattern needs omega, T_s, T_d > 0 and d >= 0")
    N = steps.shape[0] + 1
    if N < 2:
        raise ValueError("lip_pattern needs at least one step change")
    body = np.zeros((N, 3))
    for k in range(N - 1):
        psi = body[k, 2]
        c, s = math.cos(psi), math.sin(psi)
        body[k + 1, 0] = body[k, 0] + c * steps[k, 0] - s * steps[k, 1]       # (2.153)
        body[k + 1, 1] = body[k, 1] + s * steps[k, 0] + c * steps[k, 1]
        body[k + 1, 2] = psi + steps[k, 2]                                     # (2.152)
    side = np.stack([-np.sin(body[:, 2]), np.cos(body[:, 2])], axis=1) * (d / 2.0)
    foot_l = body[:, :2] + side
    foot_r = body[:, :2] - side
    k1 = np.arange(1, N + 1)
    u_ref = np.where((k1 % 2 == 1)[:, None], foot_l, foot_r)                 # (2.156)
    AT = _Phi(T_d) @ _A(omega, T_s)                                          # (2.164), corrected
    BT = _Phi(T_d) @ _B(omega, T_s)
    ATd, BTd = _A(omega, T_d), _B(omega, T_d)
    x0 = np.array([body[0, 0], body[0, 1], 0.0, 0.0])
    xN1 = np.array([body[-1, 0], body[-1, 1], 0.0, 0.0])
    nv = 4 * N + 4
    M = np.zeros((nv, nv))
    rhs = np.zeros(nv)
    iu0, iuN = 4 * N, 4 * N + 2
    r = 0
    M[r:r + 4, 0:4] = np.eye(4)                                              # x_1 - B_Td u_0 = A_Td x_0  (2.161)
    M[r:r + 4, iu0:iu0 + 2] = -BTd
    rhs[r:r + 4] = ATd @ x0
    r += 4
    for k in range(N - 1):                                                   # x_{k+1} = A_T x_k + B_T u_k (2.157)
        M[r:r + 4, 4 * (k + 1):4 * (k + 2)] = np.eye(4)
        M[r:r + 4, 4 * k:4 * (k + 1)] = -AT
        rhs[r:r + 4] = BT @ u_ref[k]
        r += 4
    M[r:r + 4, 4 * (N - 1):4 * N] = ATd                                      # A_Td x_N + B_Td u_N = x_{N+1} (2.162)
    M[r:r + 4, iuN:iuN + 2] = BTd
    rhs[r:r + 4] = xN1
    sol = np.linalg.solve(M, rhs)
    xs = np.vstack([x0, sol[:4 * N].reshape(N, 4), xN1])
    return LipPattern(body, foot_r, foot_l, u_ref, xs, sol[iu0:iu0 + 2], sol[iuN:iuN + 2], omega, T_s, T_d)
