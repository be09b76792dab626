"""The whole-body QP (dissertation eqs. 4.44-4.50) on OSQP with one fixed sparsity pattern.

Decision variables ``x = [qdd (16), f_toe_r, f_heel_r, f_toe_l, f_heel_l (3 each, world)]`` (28).
Constraints (26 rows): 6 floating-base dynamics equalities (4.25/4.49-4.50), then per contact point 5 rows of the
friction pyramid (4.31) in the world frame (flat ground, normal +z): ``fx - mu fz <= 0``, ``fx + mu fz >= 0``,
``fy - mu fz <= 0``, ``fy + mu fz >= 0``, ``fz_min <= fz <= fz_max`` (``[0, 0]`` for a swing contact, which also
zeroes its tangential force).

The pattern is the union over all phases: the qdd block of P is dense (upper triangle), the force block diagonal;
the dynamics rows of A are dense, the friction rows constant. The problem is set up once; every tick only the
values (``Px``, ``Ax``, ``q``, ``l``, ``u``) are updated in place. Because OSQP silently keeps the old matrices when an
update is rejected (dependency-notes.md), the caller's dense matrices are validated before the update and the
solution's KKT residuals are checked against them after the solve.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from bruce.control.wbc.kernels import QP_BUF_SIZE, QP_NC, QP_NX, check_solution, pack_qp_packed, qp_views

NQDD = 16
NF = 12
NX = NQDD + NF
N_DYN = 6
N_FRIC = 20
NC = N_DYN + N_FRIC
assert (NX, NC) == (QP_NX, QP_NC)       # the packed layout of the kernels
_F8 = np.dtype(np.float64)
_INF = 1e30          # OSQP_INFTY: bounds at or beyond it are infinite (the extension takes them as they are)


@dataclass
class QPResult:
    """Outcome of one solve. ``x`` is owned by the solver wrapper (overwritten next solve)."""

    ok: bool
    status: str
    status_val: int
    iterations: int
    primal_residual: float
    dual_residual: float


class WbcQP:
    """OSQP problem with a fixed pattern. Fill :attr:`P` (full symmetric 28x28; its upper triangle is pushed),
    :attr:`q`, the dynamics rows ``A[:6]`` with ``l[:6] = u[:6]`` and the normal-force bounds (rows ``6 + 5 j + 4``),
    then :meth:`solve`."""

    def __init__(self, mu: float, settings: dict, residual_check: float):
        self.mu = float(mu)
        self.residual_check = float(residual_check)
        # dense working matrices (the caller writes into them): views of one packed array, which the kernels
        # take as one argument
        self._buf = np.zeros(QP_BUF_SIZE)
        self.P, self.q, self.A, self.l, self.u = qp_views(self._buf)
        self.x = np.zeros(NX)
        self.y = np.zeros(NC)
        # constant friction rows
        for j in range(4):
            r = N_DYN + 5 * j
            c = NQDD + 3 * j
            self.A[r, c], self.A[r, c + 2] = 1.0, -self.mu
            self.A[r + 1, c], self.A[r + 1, c + 2] = 1.0, self.mu
            self.A[r + 2, c + 1], self.A[r + 2, c + 2] = 1.0, -self.mu
            self.A[r + 3, c + 1], self.A[r + 3, c + 2] = 1.0, self.mu
            self.A[r + 4, c + 2] = 1.0
            self.l[r:r + 5] = (-_INF, 0.0, -_INF, 0.0, 0.0)
            self.u[r:r + 5] = (0.0, _INF, 0.0, _INF, 0.0)
        # sparsity patterns (union over phases)
        p_mask = np.zeros((NX, NX), dtype=bool)
        p_mask[:NQDD, :NQDD] = np.triu(np.ones((NQDD, NQDD), dtype=bool))
        p_mask[np.arange(NQDD, NX), np.arange(NQDD, NX)] = True
        a_mask = self.A != 0.0
        a_mask[:N_DYN, :] = True
        self._p_idx = self._csc_flat_index(p_mask)
        self._a_idx = self._csc_flat_index(a_mask)
        self._Px = np.zeros(self._p_idx.size)
        self._Ax = np.zeros(self._a_idx.size)
        # what a kernel that fills and packs this QP in place takes (bruce.control.wbc.kernels.tasks_and_qp): the
        # dense buffer (P, q, A, l, u), the CSC indices of P's and A's entries, and their packed values
        self.packed_data = (self._buf, self._p_idx, self._a_idx, self._Px, self._Ax)
        # set up with a placeholder that has every pattern entry non-zero (so scipy keeps the pattern)
        P0 = np.where(p_mask, 1.0, 0.0) + np.eye(NX)
        A0 = np.where(a_mask, np.where(self.A != 0.0, self.A, 1.0), 0.0)
        self._P_csc = sp.csc_matrix(P0)
        self._A_csc = sp.csc_matrix(A0)
        assert self._P_csc.nnz == self._p_idx.size and self._A_csc.nnz == self._a_idx.size
        self.solver = osqp.OSQP()
        self.solver.setup(self._P_csc, self.q, self._A_csc, self.l, self.u,
                          verbose=False, warm_starting=True, polishing=False, **settings)
        # OSQP 1.x extension object: its update calls return an error code (the Python wrapper drops it) and skip
        # ~40 us of wrapper bookkeeping per tick; fall back to the public API if a version lacks it
        ext = getattr(self.solver, "_solver", None)
        self._ext = ext if (ext is not None and hasattr(ext, "update_data_vec")
                            and hasattr(ext, "update_data_mat")) else None
        # osqp builds SolverStatus with IntEnum(name, members) at import time: a checker sees no members
        self._ok_status = (int(osqp.SolverStatus.OSQP_SOLVED),  # pyright: ignore[reportAttributeAccessIssue]
                           int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE))  # pyright: ignore[reportAttributeAccessIssue]
        self._res = np.zeros(4)
        self._status_str: dict[int, str] = {}      # str(info.status) per status value (~1 us per conversion)
        self.solves = 0
        self.failures = 0
        self.rejected_updates = 0

    def set_mu(self, mu: float) -> None:
        """Friction-pyramid coefficient of the next solves (rewrites the friction rows; same sparsity pattern)."""
        mu = float(mu)
        if mu == self.mu:
            return
        self.mu = mu
        for j in range(4):
            r = N_DYN + 5 * j
            c = NQDD + 3 * j + 2
            self.A[r, c], self.A[r + 1, c], self.A[r + 2, c], self.A[r + 3, c] = -mu, mu, -mu, mu

    @staticmethod
    def _csc_flat_index(mask: np.ndarray) -> np.ndarray:
        """Flat (row-major) indices of the mask's entries in CSC order (column by column, rows ascending)."""
        cols, rows = np.nonzero(mask.T)      # nonzero of the transpose: sorted by column, then row
        return (rows * mask.shape[1] + cols).astype(np.int64)

    def solve(self) -> QPResult:
        """Push the current dense values and solve. Never raises; check ``ok``."""
        return self.solve_packed(bool(pack_qp_packed(*self.packed_data)))

    def solve_packed(self, valid: bool) -> QPResult:
        """:meth:`solve` after the caller validated and packed the data itself (``valid``: :func:`pack_qp`'s result
        on the current values, e.g. from :func:`bruce.control.wbc.kernels.tasks_and_qp`)."""
        self.solves += 1
        if not valid:
            self.rejected_updates += 1
            self.failures += 1
            return QPResult(False, "invalid data (non-finite or l > u)", -1, 0, np.inf, np.inf)
        ext = self._ext
        if ext is None:
            self.solver.update(Px=self._Px, Ax=self._Ax, q=self.q, l=self.l, u=self.u)
            res = self.solver.solve(raise_error=False)
            info, x, y = res.info, res.x, res.y
        else:
            if ext.update_data_vec(self.q, self.l, self.u) != 0 or \
                    ext.update_data_mat(self._Px, None, self._Ax, None) != 0:
                self.rejected_updates += 1
                self.failures += 1
                return QPResult(False, "update rejected by OSQP", -2, 0, np.inf, np.inf)
            ext.solve()
            info = ext.info
            sol = ext.solution                  # one binding object for both vectors (each access builds one)
            x, y = sol.x, sol.y
        st = int(info.status_val)
        status = self._status_str.get(st)
        if status is None:
            status = self._status_str[st] = str(info.status)
        if st not in self._ok_status or x is None:
            self.failures += 1
            return QPResult(False, status, st, int(info.iter), np.inf, np.inf)
        if x.dtype is not _F8 or y.dtype is not _F8:    # the extension returns float64 arrays
            x = np.asarray(x, dtype=float)
            y = np.asarray(y, dtype=float)
        r = self._res
        # residuals, the residual test and the copies into self.x / self.y in one kernel
        code = check_solution(self._buf, x, y, r, self.residual_check, self.x, self.y)
        if code == 0:
            self.failures += 1
            return QPResult(False, "non-finite solution", st, int(info.iter), np.inf, np.inf)
        r_prim, r_dual = float(r[0]), float(r[1])
        if code == 1:
            self.failures += 1
            return QPResult(False, "residual check failed (stale or rejected update?)", st, int(info.iter),
                            r_prim, r_dual)
        return QPResult(True, status, st, int(info.iter), r_prim, r_dual)
