"""The DCM footstep QP with step timing (dissertation 3.93-3.108) and the stateful planner the runtime calls each tick.

Frames and units: world frame ``w`` (x forward at start, y left), SI units, horizontal 2-vectors ``[x, y]``. The
nominal gait (lengths ``L``, offsets ``b``, velocities ``cd``) lives in the robot/heading frame and is rotated into the
world by ``R_k = Rz(yaw + k * yaw_rate * (T_s + T_f))``, the desired heading of gait cycle ``k`` (steering, 3.93).

Decision variables (Table 3.1): the footholds ``p_k`` and initial DCM offsets ``b_k`` of the next ``N`` cycles,
``eta = exp(omega T_s)`` of the current stance and the current flight duration ``T_f``. The offsets enter only through
the DCM equalities below, so they are eliminated (condensed form, ``b_k = G_k z + h_k``): OSQP solves over
``z = [p_1, ..., p_N, eta, T_f]`` (``n = 2N + 2``, coordinates relative to the current stance foot ``p_tau``) with
``2N + 2`` inequality rows. This is the same QP as Table 3.1 (4N + 2 variables, 2N equalities) with the equalities
substituted; OSQP needs far fewer iterations on it (random cold starts: median 70 vs 270, worst ~300 vs >4000).

Cost (3.93): ``sum_k |L_k - R_k L_k^nom|^2_{W_L} + |b_k - R_k b_k^nom|^2_{W_b} + w_s (eta - eta_nom)^2 +
w_f (T_f - T_f^nom)^2`` with ``L_1 = p_1 - p_tau``, ``L_k = p_k - p_{k-1}`` (3.99); the diagonal weights act on the
heading-frame axes (``R_k W R_k^T`` in the world).

Constraints (one fixed sparsity pattern, values updated in place; the first two are substituted):
- DCM at the next touchdown (3.94): stance ``p_1 + b_1 = exp(-omega tau) b_tau eta + p_tau + T_f cd_1`` with ``cd_1``
  from (3.46) evaluated at the previous solution ``T_s*`` (the nominal ``T_s`` on the first tick, section 3.4.5);
  flight ``p_1 + b_1 = xi_tau + (T_f - tau) cd_tau``.
- DCM propagation (3.95): ``p_{k+1} + b_{k+1} = eta_nom b_k + p_k + T_f^nom R_k cd_{k+1}^nom``.
- Kinematic reachability per stance leg (3.96), heading frame of the step: ``L_min <= R_k^T (L_k - T_f cd_k) <= L_max``.
  "With flight phase considered" is read as the footstep region travelling with the robot during the flight (the
  assumption behind 3.76-3.77): for ``k = 1`` the drift uses the optimized ``T_f`` and the predicted ``cd_1`` (linear in
  ``T_f``), for ``k >= 2`` the nominal ones. For walking (``T_f = 0``) this is the plain step-length box. The lateral
  limits keep the sign of the step per stance leg, so the legs never cross.
- Durations (3.97)-(3.98) plus the causality / timing-gap rules of section 3.4.5: the current phase lasts at least
  ``tau + T_g``. Re-planning stops (the plan is frozen) once ``tau + T_g >= T*`` for the cycle; ``eta`` is frozen once
  ``tau + T_g >= T_s*`` (so the stance can end) and is not a variable in flight (its column is zeroed and it is pinned).
- Fixed-timing mode: ``eta`` and ``T_f`` pinned to their nominal values (only the footholds are optimized).

Solver: OSQP 1.x, set up once (``warm_starting`` on; ``polishing`` off: OSQP 1.1 prints "Polishing not needed" on
stdout whenever no constraint is active, and the unpolished solution at eps 1e-6 is within ~1e-6 m), updated in place
with ``Px, q, Ax, l, u`` each tick (``P`` depends on the state through the eliminated offsets) via the extension
object, never re-set-up. Every pushed value is checked finite and ``l <= u``; OSQP's update return codes are checked.
A solve that is not ``SOLVED`` (or returns non-finite numbers) keeps the last valid plan and increments
``fail_count``: the planner never outputs NaN.

Runtime API (issue 6 drives the MuJoCo robot with it at 500 Hz, N = 3)::

    planner = FootstepPlanner(load_gait("bruce.walk"))
    planner.start_step("r", p_stance_xy)                   # optional: the first update() also starts a step
    plan = planner.update(t_in_step, "r", p_stance_xy, dcm_xy, yaw, (vx, vy, yaw_rate), com_xy, comv_xy)
    plan.footholds[0]   # next foothold (world xy), plan.footholds[1:] the preview steps
    plan.T_s, plan.T_s_remaining, plan.T_f, plan.T_remaining   # optimized timing of the current cycle [s]
    plan.dcm_offsets, plan.dcm_offsets_nom, plan.status, plan.fail_count
    ...                 # touchdown detected (foot switch, after T_s_min):
    planner.touchdown(p_new_stance_xy)                     # == start_step(other leg, p_new_stance_xy)

``update`` also starts a new step by itself when ``stance_leg`` differs from the current one. If the foot has not
touched down at ``plan.T_s`` the plan stays frozen (``T_remaining = 0``) until ``touchdown``. ``yaw`` is the desired
heading of the current cycle (integrate the yaw-rate command in the runtime; feed ``plan.yaw[0]`` at touchdown).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from bruce.control.dcm._qp_kernel import all_finite, assemble, offsets, plan_outputs, shifted_start, valid_push
from bruce.control.dcm.nominal import NominalGait, nominal_gait
from bruce.control.dcm.params import GaitParams

OTHER = {"l": "r", "r": "l"}
# a world-xy point or vector given to the planner: a sequence of floats or a numpy array (read as floats)
XY = Sequence[float] | np.ndarray

DEFAULT_OSQP: dict[str, Any] = {
    "verbose": False, "polishing": False, "warm_starting": True, "eps_abs": 1e-6, "eps_rel": 1e-6,
    "max_iter": 4000, "adaptive_rho": True, "check_termination": 10,
}


@dataclass(frozen=True)
class StepPlan:
    """The output of one planner tick. World frame xy [m], durations [s].

    ``footholds[k-1]`` is ``p_k`` (``footholds[0]`` the next touchdown), ``dcm_offsets[k-1]`` the planned ``b_k``
    (world axes), ``dcm_offsets_nom[k-1]`` the nominal ``R_k b_k^nom`` it is pulled toward. ``T_s`` is the planned
    duration of the current stance measured from its start, ``T_f`` the planned flight duration, ``T_remaining`` the
    time left until the next touchdown (from this tick). ``status`` is ``"solved"``, ``"frozen"`` (cut-off, plan kept),
    ``"failed"`` (OSQP status in ``osqp_status``; last valid plan kept) or ``"bad_input"`` (non-finite input; kept).
    """

    stance_leg: str
    flight: bool
    tau: float
    footholds: np.ndarray
    dcm_offsets: np.ndarray
    dcm_offsets_nom: np.ndarray
    steps_nom: np.ndarray
    yaw: np.ndarray
    T_s: float
    T_f: float
    T_remaining: float
    status: str
    osqp_status: int
    iterations: int
    fail_count: int
    solve_count: int

    @property
    def p_next(self) -> np.ndarray:
        """The next foothold ``p_1`` (world xy)."""
        return self.footholds[0]

    @property
    def xi_touchdown(self) -> np.ndarray:
        """Planned DCM at the next touchdown, ``p_1 + b_1``."""
        return self.footholds[0] + self.dcm_offsets[0]

    @property
    def T_s_remaining(self) -> float:
        """Time left in the current stance (0 in flight)."""
        return 0.0 if self.flight else max(self.T_s - self.tau, 0.0)

    @property
    def next_leg(self) -> str:
        return OTHER[self.stance_leg]


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _finite(*xs: Any) -> bool:
    isf = math.isfinite
    for x in xs:
        if x is None:
            continue
        for v in np.asarray(x, dtype=float).flat:      # 2 values: a loop beats np.all(np.isfinite(...)) (~3 us)
            if not isf(v):
                return False
    return True


class FootstepQP:
    """The condensed OSQP problem of the module docstring for ``N`` preview steps: built once, updated in place.

    Variables ``z = [p_1, ..., p_N, eta, T_f]`` (``n = 2N + 2``, relative to the current stance foot); the offsets
    ``b_k = G_k z + h_k`` are eliminated. Rows: ``2N`` reachability rows, then the ``eta`` and ``T_f`` rows. ``P`` is
    stored as a dense upper triangle (its values change every tick with the state through ``G``).
    """

    def __init__(self, N: int, settings: dict[str, Any] | None = None) -> None:
        import osqp
        import scipy.sparse as sp

        if N < 1:
            raise ValueError(f"N must be >= 1, got {N}")
        self.N = N
        n, m = 2 * N + 2, 2 * N + 2
        self.n, self.m = n, m
        self.i_eta, self.i_tf = 2 * N, 2 * N + 1
        # ---- P: dense upper triangle ----
        rows = [i for j in range(n) for i in range(j + 1)]
        cols = [j for j in range(n) for i in range(j + 1)]
        P = sp.csc_matrix((np.ones(len(rows)), (rows, cols)), shape=(n, n))
        P.sort_indices()
        assert P.nnz == len(rows)
        # ---- A ----
        ent_A: list[tuple[int, int, float]] = []
        for k in range(N):              # rows 2k: R_k^T p_k - R_k^T p_{k-1} (- R_1^T cd1 T_f for k = 0)
            r = 2 * k
            for i in range(2):
                for j in range(2):
                    ent_A.append((r + i, 2 * k + j, 1.0 if i == j else 0.0))
                    if k > 0:
                        ent_A.append((r + i, 2 * (k - 1) + j, -1.0 if i == j else 0.0))
                if k == 0:
                    ent_A.append((r + i, self.i_tf, 0.0))
        ent_A += [(2 * N, self.i_eta, 1.0), (2 * N + 1, self.i_tf, 1.0)]
        ar, ac, av = zip(*ent_A)
        A = sp.csc_matrix((np.ones(len(ent_A)), (ar, ac)), shape=(m, n))
        A.sort_indices()
        amap = self._index_map(A)
        self._Ax = np.zeros(A.nnz)
        for r_, c_, v_ in ent_A:
            self._Ax[amap[(r_, c_)]] = v_
        self.idx_tf_reach = np.array([amap[(i, self.i_tf)] for i in range(2)])
        self.idx_rot = np.array([[amap[(2 * k + i, 2 * k + j)] for i in range(2) for j in range(2)]
                                 for k in range(N)])
        self.idx_rotm = np.array([[amap[(2 * k + i, 2 * (k - 1) + j)] for i in range(2) for j in range(2)]
                                  for k in range(1, N)], dtype=np.int64).reshape(-1, 4)
        self._Px = np.zeros(P.nnz)
        for m_, (i, j) in enumerate(zip(rows, cols)):
            self._Px[m_] = 1.0 if i == j else 0.0
        self.q = np.zeros(n)
        self.l = np.zeros(m)
        self.u = np.zeros(m)
        self.G = np.zeros((N, 2, n))
        self.h = np.zeros((N, 2))
        self.H = np.zeros((n, n))
        s = dict(DEFAULT_OSQP)
        if settings:
            s.update(settings)
        self.settings = s
        self.solver = osqp.OSQP()
        Ps = P.copy()
        Ps.data = self._Px.copy()
        As = A.copy()
        As.data = self._Ax.copy()
        self.solver.setup(Ps, self.q, As, np.full(m, -1.0), np.full(m, 1.0), **s)
        # osqp builds SolverStatus with IntEnum(name, members) at import time: a checker sees no members
        self._SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)  # pyright: ignore[reportAttributeAccessIssue]
        ext = getattr(self.solver, "_solver", None)
        self._ext = ext if (ext is not None and hasattr(ext, "update_data_vec")
                            and hasattr(ext, "update_data_mat")) else None

    @staticmethod
    def _index_map(M: Any) -> dict[tuple[int, int], int]:
        out = {}
        for c in range(M.shape[1]):
            for k in range(M.indptr[c], M.indptr[c + 1]):
                out[(int(M.indices[k]), c)] = k
        return out

    def solve(self) -> tuple[np.ndarray | None, int, int]:
        """Push the current values (validated: finite, ``l <= u``) and solve. ``(z | None, status_val, iterations)``.

        Calls the OSQP 1.x extension object directly (``OSQP._solver``): the Python wrapper's ``update``/``solve``
        add ~40 us per tick (a SimpleNamespace of the info, derivative caches). The update return codes are checked.
        """
        Px, Ax, q, l, u = self._Px, self._Ax, self.q, self.l, self.u
        if not valid_push(Px, Ax, q, l, u):
            return None, -1, 0
        ext = self._ext
        if ext is None:                                   # public API fallback
            self.solver.update(q=q, l=l, u=u, Px=Px, Ax=Ax)
            res = self.solver.solve(raise_error=False)
            st, it, x = int(res.info.status_val), int(res.info.iter), res.x
        else:
            if ext.update_data_vec(q, l, u) != 0:
                return None, -2, 0
            if ext.update_data_mat(Px, None, Ax, None) != 0:
                return None, -2, 0
            ext.solve()
            info = ext.info
            st, it = int(info.status_val), int(info.iter)
            x = ext.solution.x
        if st != self._SOLVED or x is None:
            return None, st, it
        x = np.array(x, dtype=float)
        if not all_finite(x):
            return None, st, it
        return x, st, it

    def warm_start(self, x: np.ndarray) -> None:
        if all_finite(np.asarray(x, dtype=float)):
            y = np.zeros(self.m)
            if self._ext is not None:                    # what OSQP.warm_start does, without the wrapper
                self._ext.warm_start(x, y)
            else:
                self.solver.warm_start(x=x, y=y)


@dataclass
class _StepState:
    leg: str
    p0: np.ndarray
    T_s: float
    T_f: float
    eta: float
    plan: StepPlan | None = None
    x_rel: np.ndarray | None = None
    flight: bool = False
    extra: dict[str, Any] = field(default_factory=dict)


class FootstepPlanner:
    """Stateful, pure (no I/O, no clock) DCM footstep planner with step timing; call :meth:`update` every tick.

    ``params``: a :class:`~bruce.control.dcm.params.GaitParams` set; ``preview``: N (default ``params.preview``);
    ``fixed_timing``: pin the current stance/flight durations to their nominal values; ``osqp_settings``: overrides of
    :data:`DEFAULT_OSQP`.
    """

    def __init__(self, params: GaitParams, preview: int | None = None, fixed_timing: bool = False,
                 osqp_settings: dict[str, Any] | None = None) -> None:
        self.params = params
        self.N = int(preview if preview is not None else params.preview)
        self.fixed_timing = bool(fixed_timing)
        self.omega = params.omega
        self.eta_nom = math.exp(self.omega * params.T_s)
        self.eta_min = math.exp(self.omega * params.T_s_min)
        self.eta_max = math.exp(self.omega * params.T_s_max)
        self.qp = FootstepQP(self.N, osqp_settings)
        self.fail_count = 0
        self.solve_count = 0
        self.frozen_count = 0
        self._cmd_key: tuple[float, ...] | None = None
        self._nom: NominalGait | None = None
        self._yaw_key: float | None = None
        self._nom_cache: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self._QL: list[np.ndarray] = []
        self._QB: list[np.ndarray] = []
        self._R: list[np.ndarray] = []
        self._step: _StepState | None = None
        self._yaw = 0.0
        self._cmd = (0.0, 0.0, 0.0)
        WL, Wb = np.diag(params.W_L), np.diag(params.W_b)
        self._WL, self._Wb = WL, Wb
        self._isotropic = params.W_L[0] == params.W_L[1] and params.W_b[0] == params.W_b[1]
        self._b_off = np.array(params.b_offset, dtype=float)
        Lx = params.L_x
        # arrays for the compiled assembly (leg code 0 = right, 1 = left)
        self._Lmin_a = np.array([[Lx[0], params.L_y_right[0]], [Lx[0], params.L_y_left[0]]])
        self._Lmax_a = np.array([[Lx[1], params.L_y_right[1]], [Lx[1], params.L_y_left[1]]])
        N = self.N
        self._codes = {leg: np.array([(1 if lg == "l" else 0) for lg in self._legs(leg)], dtype=np.int64)
                       for leg in "lr"}
        self._Lnom = np.zeros((2, 2))
        self._bnom = np.zeros((2, 2))
        self._cdnom = np.zeros((2, 2))
        self._Ra = np.zeros((N, 2, 2))
        self._QLa = np.zeros((N, 2, 2))
        self._QBa = np.zeros((N, 2, 2))
        self._yaws = np.zeros(N)
        self._e = np.zeros(2)
        self._cd1 = np.zeros(2)
        self._rhs1 = np.zeros(2)
        self._bounds = np.zeros(8)
        self._Ln = np.zeros((N, 2))
        self._bn = np.zeros((N, 2))
        self._warm_kernel()

    # ------------------------------------------------------------------ nominal
    def nominal(self, vx: float, vy: float) -> NominalGait:
        """Nominal gait (robot frame) for the commanded velocity, cached on the command."""
        key = (vx, vy)
        if self._nom is None or key != self._cmd_key:
            p = self.params
            self._nom = nominal_gait(self.omega, p.T_s, p.T_f, vx, vy, p.d_y, p.d_x)
            self._cmd_key = key
            for code, leg in ((0, "r"), (1, "l")):
                self._Lnom[code] = self._nom.L[leg]
                self._bnom[code] = self._nom.b[leg] + self._b_off
                self._cdnom[code] = self._nom.cd[leg]
        return self._nom

    def _warm_kernel(self) -> None:
        """Compile/load the numba kernels once (before any real-time loop)."""
        qp = self.qp
        Px, Ax, q, l, u = qp._Px.copy(), qp._Ax.copy(), qp.q.copy(), qp.l.copy(), qp.u.copy()
        G, h, H = qp.G.copy(), qp.h.copy(), qp.H.copy()
        assemble(self.N, self._codes["r"], self._Lnom, self._bnom, self._cdnom, self._Ra, self._QLa, self._QBa,
                 self._e, self._cd1, self._rhs1, self._bounds, self._Lmin_a, self._Lmax_a, qp.idx_tf_reach,
                 qp.idx_rot, qp.idx_rotm, G, h, H, Px, Ax, q, l, u, self._Ln, self._bn)
        offsets(self.N, G, h, q, self._bn.copy())
        plan_outputs(self.N, G, h, q, 0.0, 0.0, np.empty((self.N, 2)), np.empty((self.N, 2)))
        shifted_start(q, np.zeros(2), self.N, 1.0, 0.0, q.copy())
        valid_push(Px, Ax, q, l, u)

    def _legs(self, leg: str) -> list[str]:
        """Stance legs of cycles 0..N+1."""
        return [leg if k % 2 == 0 else OTHER[leg] for k in range(self.N + 2)]

    def _rotations(self, yaw: float, yaw_rate: float) -> bool:
        """Update R_k, k = 1..N (returns True when P must be re-pushed)."""
        T = self.params.T_s + self.params.T_f
        key = (yaw, yaw_rate)
        if key == self._yaw_key:
            return False
        self._yaw_key = key  # type: ignore[assignment]
        self._R = [_rot(yaw + (k + 1) * yaw_rate * T) for k in range(self.N)]
        for k in range(self.N):
            self._Ra[k] = self._R[k]
            self._yaws[k] = yaw + (k + 1) * yaw_rate * T
        if self._isotropic and self._QL:
            return False
        self._QL = [R @ self._WL @ R.T for R in self._R]
        self._QB = [R @ self._Wb @ R.T for R in self._R]
        for k in range(self.N):
            self._QLa[k] = self._QL[k]
            self._QBa[k] = self._QB[k]
        return True

    def _nominal_plan(self, st: _StepState, tau: float, status: str) -> StepPlan:
        nom = self.nominal(self._cmd[0], self._cmd[1])
        N = self.N
        # R_k L^nom and R_k b^nom depend only on the stance leg, the rotations and the command: reused while those
        # keys hold (a step switch would otherwise spend ~6 tiny BLAS products, the planner's slowest tick)
        key = (st.leg, self._yaw_key, self._cmd_key)
        cached = self._nom_cache.get(key)
        if cached is None:
            legs = self._legs(st.leg)
            Ln0 = np.empty((N, 2))
            bn0 = np.empty((N, 2))
            for k in range(N):
                R = self._R[k]
                Ln0[k] = R @ nom.L[legs[k]]
                bn0[k] = R @ (nom.b[legs[k + 1]] + self._b_off)
            if len(self._nom_cache) > 8:
                self._nom_cache.clear()
            cached = self._nom_cache[key] = (Ln0, bn0)
        Ln, bn = cached[0].copy(), cached[1].copy()
        foot = np.empty((N, 2))
        p = st.p0.copy()
        for k in range(N):
            p = p + Ln[k]
            foot[k] = p
        return self._make_plan(st, tau, foot, bn.copy(), bn, Ln, status, 0, 0)

    def _make_plan(self, st: _StepState, tau: float, foot: np.ndarray, b: np.ndarray, bn: np.ndarray,
                   Ln: np.ndarray, status: str, osqp_status: int, iters: int) -> StepPlan:
        T_rem = (st.T_s + st.T_f - tau) if not st.flight else (st.T_f - tau)
        return StepPlan(st.leg, st.flight, tau, foot, b, bn, Ln, self._yaws.copy(), st.T_s, st.T_f, max(T_rem, 0.0), status,
                        osqp_status, iters, self.fail_count, self.solve_count)

    # ------------------------------------------------------------------ step switching
    def start_step(self, stance_leg: str, p_stance: XY) -> None:
        """Begin a new gait cycle standing on ``stance_leg`` (``"l"``/``"r"``) at world xy ``p_stance``.

        The previous solution, shifted by one step, warm-starts the QP; the nominal plan is the fallback plan.
        """
        if stance_leg not in OTHER:
            raise ValueError(f"stance_leg must be 'l' or 'r', got {stance_leg!r}")
        p0 = np.array(p_stance, dtype=float).reshape(2)
        if not all_finite(p0):
            raise ValueError(f"p_stance must be finite, got {p_stance!r}")
        prev = self._step
        P = self.params
        T_s0 = P.T_s
        st = _StepState(stance_leg, p0, T_s0, P.T_f, self.eta_nom)
        if not self._R:
            self._rotations(self._yaw, self._cmd[2])
        if prev is not None and prev.x_rel is not None:
            x = prev.x_rel
            xs = np.empty_like(x)
            shifted_start(x, prev.p0 - p0, self.N, self.eta_nom, P.T_f, xs)
            self.qp.warm_start(xs)
        self._step = st
        st.plan = self._nominal_plan(st, 0.0, "nominal")

    def touchdown(self, p_stance: XY) -> None:
        """The swing foot touched down at world xy ``p_stance``: it becomes the stance foot of the next cycle."""
        if self._step is None:
            raise RuntimeError("touchdown() before any start_step()")
        self.start_step(OTHER[self._step.leg], p_stance)

    @property
    def plan(self) -> StepPlan | None:
        """The last returned plan (``None`` before the first step)."""
        return None if self._step is None else self._step.plan

    # ------------------------------------------------------------------ the tick
    def update(self, t_phase: float, stance_leg: str, p_stance: XY, xi: XY, yaw: float = 0.0,
               cmd: Sequence[float] = (0.0, 0.0, 0.0), c: XY | None = None, cd: XY | None = None,
               flight: bool = False) -> StepPlan:
        """One re-plan.

        ``t_phase`` [s]: time since the current stance began (or since lift-off when ``flight``); ``stance_leg``:
        ``"l"``/``"r"`` (a change starts a new step); ``p_stance``: current stance foot (world xy; in flight the foot
        that lifted off); ``xi``: measured DCM (world xy); ``yaw``: heading of the current cycle [rad];
        ``cmd = (vx, vy, yaw_rate)`` in the heading frame [m/s, m/s, rad/s]; ``c``, ``cd``: CoM position/velocity
        (world xy), needed for the flight prediction (3.46) when ``T_f > 0`` (nominal values are used if omitted).
        """
        if stance_leg not in OTHER:
            raise ValueError(f"stance_leg must be 'l' or 'r', got {stance_leg!r}")
        P = self.params
        st = self._step
        isf = math.isfinite
        try:
            tau = float(t_phase)
            px, py, xx, xy = float(p_stance[0]), float(p_stance[1]), float(xi[0]), float(xi[1])
            yaw_f = float(yaw)
            cmd_t = (float(cmd[0]), float(cmd[1]), float(cmd[2]))
            ok = (isf(tau) and tau >= 0.0 and isf(px) and isf(py) and isf(xx) and isf(xy) and isf(yaw_f)
                  and isf(cmd_t[0]) and isf(cmd_t[1]) and isf(cmd_t[2]) and _finite(c, cd))
        except (TypeError, ValueError, IndexError):
            return self._bad_input(st)
        if not ok:
            return self._bad_input(st)
        self._yaw, self._cmd = yaw_f, cmd_t
        if st is None or st.leg != stance_leg:
            self.start_step(stance_leg, (px, py))
            st = self._step
            assert st is not None
        if flight and not st.flight:
            st.flight = True
        self._rotations(yaw_f, cmd_t[2])
        self.nominal(cmd_t[0], cmd_t[1])
        # ---- cut-off rules (section 3.4.5) ----
        Tg = P.T_g
        if st.flight:
            if tau + Tg >= st.T_f or P.T_f_max <= 0.0:
                self.frozen_count += 1
                return self._replace_status(st, "frozen", tau)
        elif tau + Tg >= st.T_s + st.T_f:
            self.frozen_count += 1
            return self._replace_status(st, "frozen", tau)
        self._solve(st, tau, px, py, xx, xy, c, cd)
        return st.plan  # type: ignore[return-value]

    def _bad_input(self, st: _StepState | None) -> StepPlan:
        """The update's inputs are not finite numbers: the last plan with status "bad_input" (none yet: an error)."""
        self.fail_count += 1
        if st is None:  # (from None: also called from an except block, whose error this one replaces)
            raise ValueError("first planner update with non-finite input") from None
        return self._replace_status(st, "bad_input")

    def _replace_status(self, st: _StepState, status: str, tau: float | None = None,
                        osqp_status: int | None = None) -> StepPlan:
        old = st.plan
        assert old is not None
        t = old.tau if tau is None else tau
        T_rem = (st.T_s + st.T_f - t) if not st.flight else (st.T_f - t)
        st.plan = StepPlan(old.stance_leg, st.flight, t, old.footholds, old.dcm_offsets, old.dcm_offsets_nom,
                           old.steps_nom, old.yaw, st.T_s, st.T_f, max(T_rem, 0.0), status,
                           old.osqp_status if osqp_status is None else osqp_status, 0,
                           self.fail_count, self.solve_count)
        return st.plan

    def _solve(self, st: _StepState, tau: float, px: float, py: float, xx: float, xy: float, c: Any,
               cd: Any) -> None:
        P = self.params
        qp = self.qp
        N = self.N
        om = self.omega
        nom = self.nominal(self._cmd[0], self._cmd[1])
        codes = self._codes[st.leg]
        Tg = P.T_g
        e, cd1, rhs1 = self._e, self._cd1, self._rhs1
        bx, by = xx - px, xy - py                           # DCM offset b_tau (QP origin = stance foot)
        nxt = 1 if codes[1] == 1 else 0
        if st.flight:
            if cd is not None:
                cd1[0], cd1[1] = float(cd[0]), float(cd[1])
            else:
                R0 = self._R[0]
                cd1[:] = R0 @ self._cdnom[nxt]
            e[0] = e[1] = 0.0
            rhs1[0], rhs1[1] = bx - tau * cd1[0], by - tau * cd1[1]
            eta_lo = eta_hi = st.eta
            tf_lo, tf_hi = max(P.T_f_min, tau + Tg), P.T_f_max
        else:
            f = math.exp(-om * tau)
            e[0], e[1] = f * bx, f * by
            if P.T_f_max > 0.0:
                if c is not None and cd is not None:
                    rem = max(st.T_s - tau, 0.0)
                    ch, sh = math.cosh(om * rem), math.sinh(om * rem)
                    cd1[0] = om * sh * (float(c[0]) - px) + ch * float(cd[0])
                    cd1[1] = om * sh * (float(c[1]) - py) + ch * float(cd[1])
                else:
                    cd1[:] = self._R[0] @ self._cdnom[nxt]
            else:
                cd1[0] = cd1[1] = 0.0
            rhs1[0] = rhs1[1] = 0.0
            if self.fixed_timing:
                eta_lo = eta_hi = self.eta_nom
                tf_lo = tf_hi = P.T_f
            else:
                if tau + Tg >= st.T_s:                      # stance duration frozen: it can end
                    eta_lo = eta_hi = st.eta
                    tf_lo = max(P.T_f_min, tau + Tg - st.T_s)
                else:
                    eta_lo = max(self.eta_min, math.exp(om * (tau + Tg)))
                    eta_hi = self.eta_max
                    tf_lo = P.T_f_min
                tf_hi = P.T_f_max
        if self.fixed_timing:
            tf_lo = tf_hi = P.T_f
        if tf_lo > tf_hi:
            tf_lo = tf_hi
        bd = self._bounds
        bd[0], bd[1], bd[2], bd[3] = eta_lo, eta_hi, tf_lo, tf_hi
        bd[4], bd[5], bd[6], bd[7] = P.T_f, P.w_s, P.w_f, self.eta_nom
        assemble(N, codes, self._Lnom, self._bnom, self._cdnom, self._Ra, self._QLa, self._QBa, e, cd1, rhs1, bd,
                 self._Lmin_a, self._Lmax_a, qp.idx_tf_reach, qp.idx_rot, qp.idx_rotm, qp.G, qp.h, qp.H, qp._Px,
                 qp._Ax, qp.q, qp.l, qp.u, self._Ln, self._bn)
        x, status, iters = qp.solve()
        self.solve_count += 1
        if x is None:
            self.fail_count += 1
            self._replace_status(st, "failed", tau, status)
            return
        foot = np.empty((N, 2))
        b = np.empty((N, 2))
        plan_outputs(N, qp.G, qp.h, x, px, py, foot, b)      # foot = x[:2N] + (px, py), b = G x + h
        if not st.flight:
            eta = min(max(float(x[2 * N]), eta_lo), eta_hi)  # Python floats: numpy scalars in min/max cost ~1 us
            st.eta = eta
            st.T_s = max(min(math.log(eta) / om, P.T_s_max), P.T_s_min, tau)
        st.T_f = min(max(float(x[2 * N + 1]), tf_lo, 0.0), tf_hi)
        st.x_rel = x
        st.p0 = np.array([px, py])
        st.plan = self._make_plan(st, tau, foot, b, self._bn.copy(), self._Ln.copy(), "solved", status, iters)


def constraint_residuals(plan: StepPlan, params: GaitParams, xi: np.ndarray, p_tau: np.ndarray, tau: float,
                         cmd: Sequence[float] = (0.0, 0.0, 0.0), cd1: np.ndarray | None = None,
                         fixed_timing: bool = False) -> dict[str, float]:
    """Largest violation of every QP constraint by a stance-phase plan (for tests and the ``bruce plan step`` CLI).

    Returns ``{"dcm_touchdown", "dcm_propagation", "reach", "T_s", "T_f"}`` in metres / seconds (0 = satisfied).
    """
    om = params.omega
    N = plan.footholds.shape[0]
    nom = nominal_gait(om, params.T_s, params.T_f, cmd[0], cmd[1], params.d_y, params.d_x)
    legs = [plan.stance_leg if k % 2 == 0 else OTHER[plan.stance_leg] for k in range(N + 2)]
    R = [_rot(float(y)) for y in plan.yaw]
    cd1 = np.zeros(2) if cd1 is None else np.asarray(cd1, float)
    eta = math.exp(om * plan.T_s)
    xi1 = math.exp(-om * tau) * (xi - p_tau) * eta + p_tau + plan.T_f * cd1
    r_td = float(np.max(np.abs(plan.footholds[0] + plan.dcm_offsets[0] - xi1)))
    eta_n = math.exp(om * params.T_s)
    r_pr = 0.0
    for k in range(N - 1):
        lhs = plan.footholds[k + 1] + plan.dcm_offsets[k + 1]
        rhs = eta_n * plan.dcm_offsets[k] + plan.footholds[k] + params.T_f * (R[k] @ nom.cd[legs[k + 2]])
        r_pr = max(r_pr, float(np.max(np.abs(lhs - rhs))))
    r_re = 0.0
    prev = p_tau
    for k in range(N):
        L = plan.footholds[k] - prev
        drift = plan.T_f * cd1 if k == 0 else params.T_f * (R[k - 1] @ nom.cd[legs[k + 1]])
        Lh = R[k].T @ (L - drift)
        lo = np.array([params.L_x[0], params.L_y(legs[k])[0]])
        hi = np.array([params.L_x[1], params.L_y(legs[k])[1]])
        r_re = max(r_re, float(np.max(np.maximum(lo - Lh, 0.0))), float(np.max(np.maximum(Lh - hi, 0.0))))
        prev = plan.footholds[k]
    ts_lo = params.T_s if fixed_timing else max(params.T_s_min, min(tau + params.T_g, params.T_s_max))
    ts_hi = params.T_s if fixed_timing else params.T_s_max
    r_ts = max(ts_lo - plan.T_s, plan.T_s - ts_hi, 0.0)
    tf_lo, tf_hi = (params.T_f, params.T_f) if fixed_timing else (params.T_f_min, params.T_f_max)
    r_tf = max(tf_lo - plan.T_f, plan.T_f - tf_hi, 0.0)
    return {"dcm_touchdown": r_td, "dcm_propagation": r_pr, "reach": r_re, "T_s": r_ts, "T_f": r_tf}
