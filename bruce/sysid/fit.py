"""Regularized least-squares identification (dissertation eq. 2.192) with a physically consistent convex prior.

    min_J   (1/N) || Y pi(J) - (tau - armature ddq) ||^2  +  lambda * sum_j D(J_j || J0_j)

over the pseudo-inertias ``J_j`` (:mod:`bruce.sysid.params`) of the fitted bodies, where ``N`` is the number of
torque rows (so the data term is the mean squared torque residual [N^2 m^2]) and

    D(J || J0) = -log det(J0^-1 J) + tr(J0^-1 J) - 4

is the log-det (Bregman / entropic) divergence of Lee, Wensing & Park (dissertation ref. [173]): convex in ``J``,
zero at the nominal ``J0``, infinite at the boundary of the positive-definite cone, so every identified body has
``m > 0`` and a positive definite pseudo-inertia. It also fixes the parameter directions that no measurement sees
(:mod:`bruce.sysid.regressor`), at the physically consistent point nearest to the nominal in this metric.
Implementation: ``J_j = L_j Jh_j L_j^T`` with ``L_j L_j^T = J0_j`` (so the variables ``Jh_j`` are near identity,
well scaled) and ``D = -log det Jh_j + tr Jh_j - 4``; cvxpy with Clarabel (SCS as fallback), the data term as
``||R pi - z||^2`` from the eigen-decomposition of the Gram matrix (a few dozen columns, any record length).

Signals: ``ddq`` from central differences of the recorded ``dq`` (or MuJoCo's ``qacc`` with ``accel="sim"``);
``dq``, ``ddq`` and ``tau`` pass the same zero-phase Butterworth low-pass; rows are decimated to ``sample_hz``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bruce.config import RobotConfig, require_keys
from bruce.errors import ConfigError, UserError
from bruce.sysid.params import (
    BODY_NAMES,
    N_PARAMS,
    params_to_link,
    pseudo_inertia,
    robot_params,
)
from bruce.sysid.regressor import (
    FixedBaseRegressor,
    body_columns,
    identifiable_basis,
    identified_bodies,
    param_scale,
)
from bruce.sysid.standing import condition_standing, projected_rows


@dataclass(frozen=True)
class FitSettings:
    """``[fit]`` of ``config/sysid.toml``."""

    sample_hz: float
    filter_cutoff_hz: float
    filter_order: int
    reg_weight: float
    accel: str                     # "diff" | "sim"
    use_wrench: bool
    wrench_weight: float           # m
    joint_params: bool
    joint_reg_weight: float

    KEYS = ("sample_hz", "filter_cutoff_hz", "filter_order", "reg_weight", "accel", "use_wrench", "wrench_weight",
            "joint_params", "joint_reg_weight")

    @classmethod
    def from_dict(cls, d: dict, **override) -> "FitSettings":
        """Every key of the table required (:func:`bruce.config.require_keys`); ``override``: the CLI's options
        (None: the file's value)."""
        d = require_keys(d, cls.KEYS, "sysid.toml [fit]")
        if d["accel"] not in ("diff", "sim"):
            raise ConfigError(f"sysid.toml [fit].accel: must be \"diff\" or \"sim\", got {d['accel']!r}")
        base = cls(float(d["sample_hz"]), float(d["filter_cutoff_hz"]), int(d["filter_order"]),
                   float(d["reg_weight"]), str(d["accel"]), bool(d["use_wrench"]), float(d["wrench_weight"]),
                   bool(d["joint_params"]), float(d["joint_reg_weight"]))
        return cls(**{**base.__dict__, **{k: v for k, v in override.items() if v is not None}})


@dataclass
class Signals:
    """Conditioned samples of one segment: ``q, dq, ddq, tau`` (N x 10)."""

    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    wrench: np.ndarray | None = None        # N x 6 hanger wrench [N, N m], when recorded


@dataclass
class FitResult:
    bodies: list[str]
    params: np.ndarray                      # 110: identified (fitted bodies) or nominal (the others)
    nominal: np.ndarray                     # 110
    report: dict = field(default_factory=dict)
    joint: np.ndarray | None = None         # 30 when fitted: armature [kg m^2], viscous [N m s/rad], Coulomb [N m]


def condition(rec: dict, s: FitSettings, segment: int) -> Signals:
    """Filtered, differentiated, decimated samples of ``segment`` (1 excitation, 2 validation)."""
    from scipy.signal import butter, filtfilt

    dt = float(rec["dt_record"])
    dq = np.asarray(rec["dq"], float)
    if s.accel == "sim":
        ddq = np.asarray(rec["ddq_sim"], float)
    elif s.accel == "diff":
        ddq = np.gradient(dq, dt, axis=0)
    else:
        raise UserError(f"accel must be 'diff' or 'sim', got {s.accel!r}")
    tau = np.asarray(rec["tau"], float)
    wrench = np.asarray(rec["wrench"], float) if ("wrench" in rec and s.use_wrench) else None
    nyq = 0.5 / dt
    if s.filter_cutoff_hz > 0 and s.filter_cutoff_hz < nyq:
        b, a = butter(s.filter_order, s.filter_cutoff_hz / nyq)
        dq, ddq, tau = (filtfilt(b, a, x, axis=0) for x in (dq, ddq, tau))
        if wrench is not None:
            wrench = filtfilt(b, a, wrench, axis=0)
    step = max(1, int(round(1.0 / (s.sample_hz * dt))))
    seg = np.asarray(rec["segment"])
    idx = np.flatnonzero(seg == segment)
    if len(idx) == 0:
        raise UserError(f"record has no samples of segment {segment}")
    idx = idx[::step]
    return Signals(np.asarray(rec["q"], float)[idx], dq[idx], ddq[idx], tau[idx],
                   None if wrench is None else wrench[idx])


def _affine_params(J) -> list:
    """cvxpy expressions of the 10 parameters of a (4 x 4 expression) pseudo-inertia."""
    return [J[3, 3], J[0, 3], J[1, 3], J[2, 3], J[1, 1] + J[2, 2], -J[0, 1], J[0, 0] + J[2, 2], -J[0, 2], -J[1, 2],
            J[0, 0] + J[1, 1]]


def identify(robot: RobotConfig, sig: Signals, s: FitSettings, bodies: list[str] | None = None) -> FitResult:
    """Fit the pseudo-inertias of ``bodies`` (default: every body with nominal mass; the torso only when the hanger
    wrench is measured) to ``sig``. Wrench rows are weighted by ``wrench_weight`` [m] (N -> N m scale)."""
    bodies = identified_bodies(robot, legs_only=sig.wrench is None) if bodies is None else bodies
    Yall, meas, Z = hung_rows(robot, sig, s)
    extra = None if Z is None else (Z, joint_nominal(np.tile(robot.actuators.joint_armature, 2)), s.joint_reg_weight)
    return solve_regularized(robot, bodies, Yall, meas, s.reg_weight, extra)


def hung_rows(robot: RobotConfig, sig: Signals, s: FitSettings) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """``(Yall (rows x 110), meas (rows), Z (rows x 30) or None)`` of hung samples: joint rows (armature removed
    unless ``joint_params``), preceded per sample by the weighted wrench rows when measured."""
    reg = FixedBaseRegressor.from_robot(robot)
    wrench = sig.wrench is not None
    Yall = reg.stack(sig.q, sig.dq, sig.ddq, wrench)
    meas = sig.tau - (0.0 if s.joint_params else sig.ddq * reg.armature)
    Z = joint_columns(sig.dq, sig.ddq) if s.joint_params else None
    if wrench:
        wts = np.r_[np.full(6, s.wrench_weight), np.ones(10)]
        meas = np.hstack([sig.wrench, meas]) * wts
        Yall = Yall * np.tile(wts, len(sig.q))[:, None]
        if Z is not None:
            Z = np.concatenate([np.zeros((len(sig.q), 6, Z.shape[1])), Z.reshape(len(sig.q), 10, -1)],
                               axis=1).reshape(-1, Z.shape[1])
    return Yall, np.asarray(meas).ravel(), Z


COULOMB_VELOCITY = 0.01
"""[rad/s] smoothing of the Coulomb friction model ``f_c tanh(dq / COULOMB_VELOCITY)``."""


def joint_columns(dq: np.ndarray, ddq: np.ndarray) -> np.ndarray:
    """((10 N) x 30) columns of the joint-side model: armature ``ddq_j``, viscous ``dq_j``, Coulomb
    ``tanh(dq_j / COULOMB_VELOCITY)`` for each joint j (row j of each sample)."""
    n = dq.shape[0]
    Z = np.zeros((n, 10, 30))
    j = np.arange(10)
    Z[:, j, j] = ddq
    Z[:, j, 10 + j] = dq
    Z[:, j, 20 + j] = np.tanh(dq / COULOMB_VELOCITY)
    return Z.reshape(n * 10, 30)


def joint_nominal(armature: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nominal joint-side parameters (config armature, no friction) and their prior scales."""
    nom = np.r_[armature, np.zeros(20)]
    scale = np.r_[armature, np.full(20, 0.05)]
    return nom, scale


def solve_regularized(robot: RobotConfig, bodies: list[str], Yall: np.ndarray, meas: np.ndarray,
                      reg_weight: float, extra: tuple | None = None) -> FitResult:
    """The convex problem of the module docstring for any linear model ``meas = Yall pi`` (``Yall``: rows x 110,
    ``meas`` already free of the armature term); bodies not in ``bodies`` are held at their nominal values.
    ``extra = (Z, (nominal, scale), weight)`` adds non-negative joint-side parameters ``theta`` (``meas = Yall pi +
    Z theta``) with the prior ``weight * ||(theta - nominal) / scale||^2``."""
    import cvxpy as cp

    pi0 = robot_params(robot)
    cols = body_columns(bodies)
    fixed = np.setdiff1d(np.arange(len(pi0)), cols)
    y = meas - Yall[:, fixed] @ pi0[fixed]
    Y = Yall[:, cols] if extra is None else np.hstack([Yall[:, cols], extra[0]])
    n = len(y)
    G = Y.T @ Y / n
    g = Y.T @ y / n
    e, V = np.linalg.eigh(G)
    keep = e > 1e-14 * e[-1]
    R = np.sqrt(e[keep])[:, None] * V[:, keep].T
    z = (V[:, keep].T @ g) / np.sqrt(e[keep])

    Jh = [cp.Variable((4, 4), symmetric=True) for _ in bodies]
    Ls = [np.linalg.cholesky(pseudo_inertia(pi0[BODY_NAMES.index(b) * N_PARAMS:(BODY_NAMES.index(b) + 1)
                                                * N_PARAMS])) for b in bodies]
    pis = [cp.hstack(_affine_params(L @ X @ L.T)) for L, X in zip(Ls, Jh)]
    pi = cp.hstack(pis)
    div = sum(-cp.log_det(X) + cp.trace(X) - 4 for X in Jh)
    cons = []
    if extra is None:
        obj = cp.sum_squares(R @ pi - z) + reg_weight * div
    else:
        (nom, scale), w = extra[1], extra[2]
        theta = cp.Variable(len(nom))
        cons.append(theta >= 0)
        obj = (cp.sum_squares(R @ cp.hstack([pi, theta]) - z) + reg_weight * div
               + w * cp.sum_squares(cp.multiply(theta - nom, 1.0 / scale)))
    prob = cp.Problem(cp.Minimize(obj), cons)
    status = None
    for solver in ("CLARABEL", "SCS"):
        try:
            prob.solve(solver=solver)
            status = prob.status
            if status in ("optimal", "optimal_inaccurate"):
                break
        except cp.error.SolverError:
            continue
    if status not in ("optimal", "optimal_inaccurate"):
        raise RuntimeError(f"identification problem not solved (status {status})")
    out = pi0.copy()
    out[cols] = np.asarray(pi.value, float)
    res = FitResult(bodies, out, pi0)
    x = out[cols]
    if extra is not None:
        res.joint = np.maximum(np.asarray(theta.value, float), 0.0)
        x = np.r_[x, res.joint]
    res.report["solver"] = prob.solver_stats.solver_name
    res.report["status"] = status
    res.report["data_rms_fit"] = float(np.sqrt(np.mean((Y @ x - y) ** 2)))
    res.report["divergence"] = float(div.value)
    return res


def torque_rms(robot: RobotConfig, pi: np.ndarray, sig: Signals, joint: np.ndarray | None = None) -> float:
    """RMS [N m] over all joints and samples of ``tau - prediction(pi)``; with ``joint`` (30, see
    :func:`joint_columns`) its armature and friction replace the config armature."""
    reg = FixedBaseRegressor.from_robot(robot)
    pred = reg.torques(pi, sig.q, sig.dq, sig.ddq)
    if joint is not None:
        pred = pred - sig.ddq * reg.armature + (joint_columns(sig.dq, sig.ddq) @ joint).reshape(-1, 10)
    return float(np.sqrt(np.mean((sig.tau - pred) ** 2)))


def body_table(res: FitResult, truth: np.ndarray | None) -> list[dict]:
    """Per fitted body: nominal / identified (/ true) mass, COM, minimum pseudo-inertia eigenvalue."""
    rows = []
    for b in res.bodies:
        i = BODY_NAMES.index(b) * N_PARAMS
        p, p0 = res.params[i:i + N_PARAMS], res.nominal[i:i + N_PARAMS]
        li, li0 = params_to_link(p), params_to_link(p0)
        row = {"body": b, "mass_nominal": li0.mass, "mass": li.mass, "com": li.com.tolist(),
               "com_nominal": li0.com.tolist(), "pseudo_inertia_min_eig": float(np.linalg.eigvalsh(pseudo_inertia(p))[0])}
        if truth is not None:
            lt = params_to_link(truth[i:i + N_PARAMS])
            row["mass_true"] = lt.mass
            row["mass_rel_err"] = abs(li.mass - lt.mass) / lt.mass
            row["mass_rel_err_nominal"] = abs(li0.mass - lt.mass) / lt.mass
            row["com_err_m"] = float(np.linalg.norm(li.com - lt.com))
            row["com_err_nominal_m"] = float(np.linalg.norm(li0.com - lt.com))
        rows.append(row)
    return rows


def identifiable_error(robot: RobotConfig, res: FitResult, truth: np.ndarray, wrench: bool = False
                       ) -> tuple[float, float]:
    """Relative error of the identifiable parameter combinations (scaled coordinates), identified and nominal."""
    reg = FixedBaseRegressor.from_robot(robot)
    cols = body_columns(res.bodies)
    scale = param_scale(robot, res.bodies)
    B = identifiable_basis(reg, robot, res.bodies, wrench=wrench)
    x_t, x_i, x_0 = (B.T @ (v[cols] / scale) for v in (truth, res.params, res.nominal))
    nt = float(np.linalg.norm(x_t))
    return float(np.linalg.norm(x_i - x_t) / nt), float(np.linalg.norm(x_0 - x_t) / nt)


def fit_record(robot: RobotConfig, rec: dict, s: FitSettings, holdout: dict | None = None) -> FitResult:
    """Identify from segment 1 of ``rec`` and evaluate on the held-out segment 2 (of ``holdout``, default ``rec``);
    the report holds ``rms_nominal``, ``rms_identified``, ``rms_reduction`` and, when the record carries the
    simulated truth, ``rms_true``, per-body mass errors and ``mass_rel_err_max``."""
    if _is_standing(rec):
        return _fit_standing(robot, rec, s, holdout)
    sig = condition(rec, s, 1)
    res = identify(robot, sig, s)
    val = condition(holdout if holdout is not None else rec, s, 2)
    rep = res.report
    rep["n_rows_fit"] = int(sig.tau.size + (0 if sig.wrench is None else sig.wrench.size))
    rep["wrench_rows"] = sig.wrench is not None
    if res.joint is not None:
        rep["joint"] = {"armature": res.joint[:10], "viscous": res.joint[10:20], "coulomb": res.joint[20:]}
    rep["n_rows_validation"] = int(val.tau.size)
    rep["rms_nominal"] = torque_rms(robot, res.nominal, val)
    rep["rms_identified"] = torque_rms(robot, res.params, val, res.joint)
    rep["rms_reduction"] = rep["rms_nominal"] / max(rep["rms_identified"], 1e-300)
    truth = None
    if "true_params" in rec:  # simulated record: the simulated robot's parameters are known
        truth = np.asarray(rec["true_params"], float)
        tj = np.asarray(rec["true_joint"], float) if "true_joint" in rec else None
        rep["rms_true"] = torque_rms(robot, truth, val, tj)
        if tj is not None and res.joint is not None:
            rep["joint_true"] = {"armature": tj[:10], "viscous": tj[10:20], "coulomb": tj[20:]}
        rep["identifiable_rel_err"], rep["identifiable_rel_err_nominal"] = identifiable_error(
            robot, res, truth, wrench=sig.wrench is not None)
    _report_bodies(res, truth)
    return res


def _fit_standing(robot: RobotConfig, rec: dict, s: FitSettings, holdout: dict | None) -> FitResult:
    """Standing record (:mod:`bruce.sysid.standing`): contact-projected rows; the RMS figures are of the projected
    residual ``N^T (Y pi - S^T tau + armature a)`` [N m] (the contact forces, hence the joint torques, are not
    predictable without a contact model)."""
    args = (s.sample_hz, s.filter_cutoff_hz, s.filter_order)
    Yf, yf = projected_rows(robot, condition_standing(rec, *args, 1))
    res = solve_regularized(robot, identified_bodies(robot, legs_only=False), Yf, yf, s.reg_weight)
    Yv, yv = projected_rows(robot, condition_standing(holdout if holdout is not None else rec, *args, 2))
    rms = lambda pi: float(np.sqrt(np.mean((Yv @ pi - yv) ** 2)))  # noqa: E731
    rep = res.report
    rep.update(mode="standing", wrench_rows=False, n_rows_fit=int(len(yf)), n_rows_validation=int(len(yv)),
               rms_nominal=rms(res.nominal), rms_identified=rms(res.params))
    rep["rms_reduction"] = rep["rms_nominal"] / max(rep["rms_identified"], 1e-300)
    truth = np.asarray(rec["true_params"], float) if "true_params" in rec else None
    if truth is not None:
        rep["rms_true"] = rms(truth)
    _report_bodies(res, truth)
    return res


def _report_bodies(res: FitResult, truth: np.ndarray | None) -> None:
    """Per-body table, physical consistency and (simulated records, ``truth`` known) the mass errors, into
    ``res.report``."""
    rep = res.report
    rows = body_table(res, truth)
    rep["bodies"] = rows
    rep["physically_consistent"] = all(r["mass"] > 0 and r["pseudo_inertia_min_eig"] > 0 for r in rows)
    if truth is not None:
        rep["mass_rel_err_max"] = max(r["mass_rel_err"] for r in rows)
        rep["mass_rel_err_max_nominal"] = max(r["mass_rel_err_nominal"] for r in rows)
        m_t = sum(r["mass_true"] for r in rows)
        rep["fitted_mass_sum_rel_err"] = abs(sum(r["mass"] for r in rows) - m_t) / m_t
        rep["fitted_mass_sum_rel_err_nominal"] = abs(sum(r["mass_nominal"] for r in rows) - m_t) / m_t


def _is_standing(rec: dict) -> bool:
    return str(np.asarray(rec.get("mode", "hung"))) == "standing"


def fit_records(robot: RobotConfig, recs: list[dict], s: FitSettings,
                holdouts: list[dict] | None = None) -> FitResult:
    """One fit from several records (e.g. hung for the legs + standing for the torso and total mass): their fit
    rows are stacked; the RMS figures are over all validation rows (joint torques of hung records, projected
    residuals of standing ones). Simulated records must simulate the same robot."""
    truths = [np.asarray(r["true_params"], float) for r in recs if "true_params" in r]
    if any(not np.array_equal(t, truths[0]) for t in truths):
        raise UserError("the records simulate different robots (different --perturb seeds)")
    if s.joint_params and any(_is_standing(r) for r in recs):
        raise UserError("--joint-params is supported for hung records only")
    args = (s.sample_hz, s.filter_cutoff_hz, s.filter_order)
    Ys, ys, Zs, torso = [], [], [], False
    for rec in recs:
        if _is_standing(rec):
            Y, y = projected_rows(robot, condition_standing(rec, *args, 1))
            Z, torso = None, True
        else:
            sig = condition(rec, s, 1)
            Y, y, Z = hung_rows(robot, sig, s)
            torso = torso or sig.wrench is not None
        Ys.append(Y)
        ys.append(y)
        Zs.append(Z)
    extra = None
    if s.joint_params:
        extra = (np.vstack(Zs), joint_nominal(np.tile(robot.actuators.joint_armature, 2)), s.joint_reg_weight)
    res = solve_regularized(robot, identified_bodies(robot, legs_only=not torso), np.vstack(Ys), np.concatenate(ys),
                            s.reg_weight, extra)
    truth = truths[0] if truths else None
    tj = next((np.asarray(r["true_joint"], float) for r in recs if "true_joint" in r), None)
    resid: dict[str, list] = {"nominal": [], "identified": [], "true": []}
    reg = FixedBaseRegressor.from_robot(robot)
    for rec in (holdouts if holdouts is not None else recs):
        if _is_standing(rec):
            Yv, yv = projected_rows(robot, condition_standing(rec, *args, 2))

            def f(pi, joint=None, Yv=Yv, yv=yv):
                return Yv @ pi - yv
        else:
            val = condition(rec, s, 2)

            def f(pi, joint=None, val=val):
                pred = reg.torques(pi, val.q, val.dq, val.ddq)
                if joint is not None:
                    pred = pred - val.ddq * reg.armature + (joint_columns(val.dq, val.ddq) @ joint).reshape(-1, 10)
                return (val.tau - pred).ravel()
        resid["nominal"].append(f(res.nominal))
        resid["identified"].append(f(res.params, res.joint))
        if truth is not None:
            resid["true"].append(f(truth, tj))
    rms = {k: float(np.sqrt(np.mean(np.concatenate(v) ** 2))) for k, v in resid.items() if v}
    rep = res.report
    rep.update(mode="combined", records=len(recs), wrench_rows=torso, n_rows_fit=int(sum(len(y) for y in ys)),
               rms_nominal=rms["nominal"], rms_identified=rms["identified"])
    rep["rms_reduction"] = rep["rms_nominal"] / max(rep["rms_identified"], 1e-300)
    if "true" in rms:
        rep["rms_true"] = rms["true"]
    if res.joint is not None:
        rep["joint"] = {"armature": res.joint[:10], "viscous": res.joint[10:20], "coulomb": res.joint[20:]}
    _report_bodies(res, truth)
    return res
