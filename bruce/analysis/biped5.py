"""The 3D 5-link biped of DeHart, Gorbet & Kulic (Section V), made exact by ``shared/reference/biped5-model.md``.

Frames and coordinates (world z up; the walking direction is +y, the hip bar lies along the body x axis):

- Pose (key-pose) angles ``q = (px, py, bx, by, lx, ly, k)`` [rad]: absolute stance-leg, body and swing-thigh
  angles (``R = Ry(q_y) Rx(q_x)``, passive yaw 0) and the relative swing knee. Joint angles are differences:
  stance hip ``(bx - px, by - py)`` (x then y, parent the stance thigh), swing hip ``(ly - by, lx - bx)``
  (y then x, parent the body). The stance knee is straight. Link orientations follow from the tree:
  ``R_b = R_p Rx(bx - px) Ry(by - py)``, ``R_l = R_b Ry(ly - by) Rx(lx - bx)``, swing shank
  ``R_l Rx(-k)`` (the knee flexes the shank toward -y; by the x-mirror symmetry of the ranges (23) the sign
  does not change any grid mean).
- Augmented coordinates (12): virtual prismatic x, y, z at the contact; the passive spherical joint as the
  stance shank's world angular velocity (3; any parameterisation gives the same gains); the 6 actuated joints
  ``a = (stance knee, stance hip x, stance hip y, swing hip y, swing hip x, swing knee)``.
- Links: point masses at their COMs, plus, if ``r_i > 0``, a thin-rod inertia ``m_i r_i^2`` about the two
  axes perpendicular to the link axis through its COM (zero about the link axis). COMs are measured from the
  lower joint of each link (shank from its foot end, thigh from the knee, body from the hip-bar midpoint).
"""

from __future__ import annotations

import functools
import itertools
import math
import sys
import time
from dataclasses import asdict, dataclass
from typing import Callable

import numba as nb
import numpy as np

from bruce.analysis import kernels as K
from bruce.analysis.gains import GAIN_NAMES
from bruce.config import load_toml
from bruce.errors import UserError

PARAM_NAMES = ("mb", "lb", "mt", "lt", "cb", "ct", "cs", "rb", "rt", "rs")
POSE_NAMES = ("px", "py", "bx", "by", "lx", "ly", "k")
ACTUATED = ("stance_knee", "stance_hip_x", "stance_hip_y", "swing_hip_y", "swing_hip_x", "swing_knee")
LINKS = ("stance_shank", "stance_thigh", "body", "swing_thigh", "swing_shank")
NORM_KEYS = ("1", "2", "inf")
NA = 6
BOUND_TOL = 1e-4
"""Parameters typed up to this far outside a Table II bound are accepted and clipped onto it."""


@dataclass(frozen=True)
class Biped5Params:
    """Table II ratios. ``mb = m_b/m, lb = l_b/l, mt = m_t/m_l, lt = l_t/l_l, c* = c_i/l_i, r* = r_i/l_i``."""

    mb: float
    lb: float
    mt: float
    lt: float
    cb: float
    ct: float
    cs: float
    rb: float = 0.0
    rt: float = 0.0
    rs: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, n) for n in PARAM_NAMES])

    @classmethod
    def from_array(cls, x: np.ndarray) -> "Biped5Params":
        vals = [float(v) for v in x]
        return cls(*vals)

    def as_dict(self) -> dict[str, float]:
        return asdict(self)


@dataclass(frozen=True)
class Biped5Config:
    """``config/gains.toml`` section ``[biped5]``: totals, Table II bounds, ranges (23), Section VI weights."""

    mass_total: float
    length_total: float
    hip_width_ratio: float
    bounds: dict[str, tuple[float, float]]
    pose_ranges: dict[str, tuple[float, float]]
    weights: dict[str, np.ndarray]

    def lower(self, names: tuple[str, ...] = PARAM_NAMES) -> np.ndarray:
        return np.array([self.bounds[n][0] for n in names])

    def upper(self, names: tuple[str, ...] = PARAM_NAMES) -> np.ndarray:
        return np.array([self.bounds[n][1] for n in names])


def load_biped5(name: str = "gains") -> Biped5Config:
    """Read the ``[biped5]`` section of ``config/<name>.toml``."""
    d = load_toml(name)["biped5"]
    return Biped5Config(
        mass_total=float(d["mass_total"]), length_total=float(d["length_total"]),
        hip_width_ratio=float(d["hip_width_ratio"]),
        bounds={n: (float(d["bounds"][n][0]), float(d["bounds"][n][1])) for n in PARAM_NAMES},
        pose_ranges={n: (float(d["pose_ranges"][n][0]), float(d["pose_ranges"][n][1])) for n in POSE_NAMES},
        weights={k: np.asarray(v, float) for k, v in d["weights"].items()},
    )


def parse_params(text: str, cfg: Biped5Config | None = None) -> Biped5Params:
    """Parse ``"mb=..,lb=..,mt=..,lt=..,cb=..,ct=..,cs=..[,rb=..,rt=..,rs=..]"``; checks Table II bounds when
    ``cfg`` is given. Raises :class:`UserError` on bad input."""
    vals: dict[str, float] = {}
    for item in text.split(","):
        item = item.strip()
        if not item:
            continue
        if "=" not in item:
            raise UserError(f"--params: expected name=value, got {item!r}")
        k, v = (s.strip() for s in item.split("=", 1))
        if k not in PARAM_NAMES:
            raise UserError(f"--params: unknown parameter {k!r} (known: {', '.join(PARAM_NAMES)})")
        try:
            x = float(v)
        except ValueError:
            raise UserError(f"--params: {k} is not a number: {v!r}") from None
        if not math.isfinite(x):
            raise UserError(f"--params: {k} must be finite")
        vals[k] = x
    missing = [n for n in PARAM_NAMES[:7] if n not in vals]
    if missing:
        raise UserError(f"--params: missing {', '.join(missing)}")
    if cfg is not None:
        for n, x in vals.items():
            lo, hi = cfg.bounds[n]
            if not (lo - BOUND_TOL <= x <= hi + BOUND_TOL):
                raise UserError(f"--params: {n}={x:g} outside Table II bounds [{lo:g}, {hi:g}]")
            vals[n] = min(max(x, lo), hi)  # values typed with a few digits (1/3 as 0.33333) snap onto the bound
    return Biped5Params(**vals)


def physical(p: Biped5Params, m: float = 50.0, l: float = 1.0, hip_width_ratio: float = 0.2) -> np.ndarray:
    """The kernel's link table ``[m, l_h, l_s, l_t, c_s, c_t, c_b, m_s, m_t, m_b, I_s, I_t, I_b]`` (SI;
    ``I_i = m_i r_i^2``)."""
    mb = p.mb * m
    ml = 0.5 * (m - mb)
    mt = p.mt * ml
    ms = ml - mt
    lb = p.lb * l
    ll = l - lb
    lt = p.lt * ll
    ls = ll - lt
    rb, rt, rs = p.rb * lb, p.rt * lt, p.rs * ls
    return np.array([m, hip_width_ratio * l, ls, lt, p.cs * ls, p.ct * lt, p.cb * lb, ms, mt, mb,
                     ms * rs * rs, mt * rt * rt, mb * rb * rb])


# --------------------------------------------------------------------------------------------- kernels (numba)

@nb.njit(cache=True)
def _mul_rx(R: np.ndarray, a: float, out: np.ndarray) -> None:
    """``out = R Rx(a)`` (out must not alias R)."""
    c, s = np.cos(a), np.sin(a)
    for i in range(3):
        out[i, 0] = R[i, 0]
        out[i, 1] = R[i, 1] * c + R[i, 2] * s
        out[i, 2] = -R[i, 1] * s + R[i, 2] * c


@nb.njit(cache=True)
def _mul_ry(R: np.ndarray, a: float, out: np.ndarray) -> None:
    """``out = R Ry(a)`` (out must not alias R)."""
    c, s = np.cos(a), np.sin(a)
    for i in range(3):
        out[i, 0] = R[i, 0] * c - R[i, 2] * s
        out[i, 1] = R[i, 1]
        out[i, 2] = R[i, 0] * s + R[i, 2] * c


@nb.njit(cache=True)
def _kinematics(phys: np.ndarray, q: np.ndarray, pz: float, com: np.ndarray, zax: np.ndarray, axis: np.ndarray,
                orig: np.ndarray, Rw: np.ndarray) -> None:
    """Link COMs ``com`` (5, 3) and link axes ``zax`` (5, 3), joint axes ``axis`` (6, 3) and joint origins
    ``orig`` (6, 3) in world, contact at the origin. ``Rw`` (7, 3, 3) is scratch (link/intermediate frames)."""
    lh, ls, lt, cs, ct, cb = phys[1], phys[2], phys[3], phys[4], phys[5], phys[6]
    px, py, bx, by, lx, ly, k = q[0], q[1], q[2], q[3], q[4], q[5], q[6]
    Rz, Rp, Ri, Rb, Rj, Rl, Rs = Rw[0], Rw[1], Rw[2], Rw[3], Rw[4], Rw[5], Rw[6]
    cz, sz = np.cos(pz), np.sin(pz)
    Rz[0, 0], Rz[0, 1], Rz[0, 2] = cz, -sz, 0.0
    Rz[1, 0], Rz[1, 1], Rz[1, 2] = sz, cz, 0.0
    Rz[2, 0], Rz[2, 1], Rz[2, 2] = 0.0, 0.0, 1.0
    _mul_ry(Rz, py, Ri)
    _mul_rx(Ri, px, Rp)          # R_p = Rz(pz) Ry(py) Rx(px)
    _mul_rx(Rp, bx - px, Ri)     # stance hip x (thigh side)
    _mul_ry(Ri, by - py, Rb)     # stance hip y (pelvis side) -> body
    _mul_ry(Rb, ly - by, Rj)     # swing hip y (pelvis side)
    _mul_rx(Rj, lx - bx, Rl)     # swing hip x (thigh side) -> swing thigh
    _mul_rx(Rl, -k, Rs)          # swing knee flexion -> swing shank
    for d in range(3):
        zp = Rp[d, 2]
        K1 = ls * zp
        H1 = K1 + lt * zp
        H2 = H1 + lh * Rb[d, 0]
        Mh = H1 + 0.5 * lh * Rb[d, 0]
        K2 = H2 - lt * Rl[d, 2]
        com[0, d] = cs * zp
        com[1, d] = K1 + ct * zp
        com[2, d] = Mh + cb * Rb[d, 2]
        com[3, d] = K2 + ct * Rl[d, 2]
        com[4, d] = K2 - (ls - cs) * Rs[d, 2]
        zax[0, d] = zp
        zax[1, d] = zp
        zax[2, d] = Rb[d, 2]
        zax[3, d] = Rl[d, 2]
        zax[4, d] = Rs[d, 2]
        axis[0, d] = Rp[d, 0]
        orig[0, d] = K1
        axis[1, d] = Rp[d, 0]
        orig[1, d] = H1
        axis[2, d] = Ri[d, 1]
        orig[2, d] = H1
        axis[3, d] = Rb[d, 1]
        orig[3, d] = H2
        axis[4, d] = Rj[d, 0]
        orig[4, d] = H2
        axis[5, d] = -Rl[d, 0]  # the knee coordinate is k (flexion), R_s = R_l Rx(-k)
        orig[5, d] = K2


@nb.njit(cache=True)
def _augmented(phys: np.ndarray, q: np.ndarray, pz: float, H: np.ndarray, c: np.ndarray, com: np.ndarray,
               zax: np.ndarray, axis: np.ndarray, orig: np.ndarray, Jl: np.ndarray, Jw: np.ndarray,
               Rw: np.ndarray) -> None:
    """Augmented inertia ``H`` (12, 12) ``= sum_i m_i Jl_i^T Jl_i + Jw_i^T I_i Jw_i`` and COM ``c`` (3,)."""
    m = phys[0]
    masses = (phys[7], phys[8], phys[9], phys[8], phys[7])
    inert = (phys[10], phys[11], phys[12], phys[11], phys[10])
    n_anc = (0, 1, 3, 5, 6)
    _kinematics(phys, q, pz, com, zax, axis, orig, Rw)
    for r in range(12):
        for s in range(12):
            H[r, s] = 0.0
    c[:] = 0.0
    for b in range(5):
        mi = masses[b]
        r0, r1, r2 = com[b, 0], com[b, 1], com[b, 2]
        for d in range(3):
            c[d] += mi * com[b, d]
        nc = 6 + n_anc[b]
        for d in range(3):
            for j in range(12):
                Jl[d, j] = 0.0
                Jw[d, j] = 0.0
            Jl[d, d] = 1.0
            Jw[d, 3 + d] = 1.0
        # passive: e_k x r
        Jl[1, 3] = -r2
        Jl[2, 3] = r1
        Jl[0, 4] = r2
        Jl[2, 4] = -r0
        Jl[0, 5] = -r1
        Jl[1, 5] = r0
        for j in range(n_anc[b]):
            a0, a1, a2 = axis[j, 0], axis[j, 1], axis[j, 2]
            d0, d1, d2 = r0 - orig[j, 0], r1 - orig[j, 1], r2 - orig[j, 2]
            Jl[0, 6 + j] = a1 * d2 - a2 * d1
            Jl[1, 6 + j] = a2 * d0 - a0 * d2
            Jl[2, 6 + j] = a0 * d1 - a1 * d0
            Jw[0, 6 + j] = a0
            Jw[1, 6 + j] = a1
            Jw[2, 6 + j] = a2
        Ii = inert[b]
        z0, z1, z2 = zax[b, 0], zax[b, 1], zax[b, 2]
        for r in range(nc):
            zr = z0 * Jw[0, r] + z1 * Jw[1, r] + z2 * Jw[2, r]
            for s in range(r, nc):
                v = mi * (Jl[0, r] * Jl[0, s] + Jl[1, r] * Jl[1, s] + Jl[2, r] * Jl[2, s])
                if Ii != 0.0:
                    zs = z0 * Jw[0, s] + z1 * Jw[1, s] + z2 * Jw[2, s]
                    v += Ii * (Jw[0, r] * Jw[0, s] + Jw[1, r] * Jw[1, s] + Jw[2, r] * Jw[2, s] - zr * zs)
                H[r, s] += v
    for r in range(12):
        for s in range(r + 1, 12):
            H[s, r] = H[r, s]
    for d in range(3):
        c[d] /= m


@nb.njit(cache=True)
def _grid_kernel(phys: np.ndarray, grid: np.ndarray, wg: np.ndarray, Wa_inv: np.ndarray, sums: np.ndarray) -> int:
    """Sum of the norms (4 gains x 3 rows x 3 norms) over the full product grid ``grid`` (7, N); returns the
    number of poses with singular ``Hbar_aa`` (pseudo-inverted)."""
    N = grid.shape[1]
    H = np.zeros((12, 12))
    c = np.zeros(3)
    com = np.zeros((5, 3))
    zax = np.zeros((5, 3))
    axis = np.zeros((6, 3))
    orig = np.zeros((6, 3))
    Jl = np.zeros((3, 12))
    Jw = np.zeros((3, 12))
    Rw = np.zeros((7, 3, 3))
    Hpp_inv = np.zeros((3, 3))
    X = np.zeros((3, 6))
    Hb0a = np.zeros((3, 6))
    Hbaa = np.zeros((6, 6))
    L = np.zeros((6, 6))
    M = np.zeros((3, 6))
    A = np.zeros((2, 6))
    G = np.zeros((4, 2, 6))
    nrm = np.zeros((4, 3, 3))
    q = np.zeros(7)
    sums[:] = 0.0
    n_sing = 0
    total = N ** 7
    for idx in range(total):
        rem = idx
        for d in range(6, -1, -1):
            q[d] = grid[d, rem % N]
            rem //= N
        _augmented(phys, q, 0.0, H, c, com, zax, axis, orig, Jl, Jw, Rw)
        if K.gains_and_norms_kernel(H, c, phys[0], wg, Wa_inv, Hpp_inv, X, Hb0a, Hbaa, L, M, A, G, nrm):
            n_sing += 1
        for g in range(4):
            for r in range(3):
                for n in range(3):
                    sums[g, r, n] += nrm[g, r, n]
    return n_sing


# --------------------------------------------------------------------------------------------- Python API

class _Work:
    def __init__(self) -> None:
        self.com = np.zeros((5, 3))
        self.zax = np.zeros((5, 3))
        self.axis = np.zeros((6, 3))
        self.orig = np.zeros((6, 3))
        self.Jl = np.zeros((3, 12))
        self.Jw = np.zeros((3, 12))
        self.Rw = np.zeros((7, 3, 3))


def augmented_inertia(p: Biped5Params, pose: np.ndarray, m: float = 50.0, l: float = 1.0,
                      hip_width_ratio: float = 0.2, pz: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(H' (12, 12), c (3,))`` of one key pose ``(px, py, bx, by, lx, ly, k)`` [rad] (see module docstring)."""
    w = _Work()
    H = np.zeros((12, 12))
    c = np.zeros(3)
    _augmented(physical(p, m, l, hip_width_ratio), np.asarray(pose, float), float(pz), H, c, w.com, w.zax,
               w.axis, w.orig, w.Jl, w.Jw, w.Rw)
    return H, c


def stick_points(p: Biped5Params, pose: np.ndarray, m: float = 50.0, l: float = 1.0,
                 hip_width_ratio: float = 0.2) -> dict[str, np.ndarray]:
    """World points for drawing: the chain contact-knee-hip-hip-knee-foot (6, 3) and link COMs (5, 3)."""
    phys = physical(p, m, l, hip_width_ratio)
    w = _Work()
    _kinematics(phys, np.asarray(pose, float), 0.0, w.com, w.zax, w.axis, w.orig, w.Rw)
    ls = phys[2]
    foot2 = w.orig[5] - ls * w.zax[4]
    chain = np.array([np.zeros(3), w.orig[0], w.orig[1], w.orig[3], w.orig[5], foot2])
    return {"chain": chain, "com": w.com.copy(), "body_top": w.com[2].copy(),
            "hip_mid": 0.5 * (w.orig[1] + w.orig[3])}


def pose_grid(cfg: Biped5Config, n: int) -> np.ndarray:
    """(7, n): ``n`` values per range (23) including both endpoints (``n = 1``: the midpoints)."""
    if n < 1:
        raise UserError(f"--grid must be >= 1, got {n}")
    out = np.empty((7, n))
    for i, name in enumerate(POSE_NAMES):
        lo, hi = cfg.pose_ranges[name]
        out[i] = np.linspace(lo, hi, n) if n > 1 else 0.5 * (lo + hi)
    return out


def weights(wg: np.ndarray | None, wa: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Diagonal gain weight (2,) and the inverse actuator weight (6, 6) for the kernel (None = identity).

    ``wa`` may be a diagonal (6,) or a full SPD (6, 6) matrix."""
    wg2 = np.ones(2) if wg is None else np.asarray(wg, float).reshape(2)
    if wa is None:
        Wa_inv = np.eye(NA)
    else:
        W = np.asarray(wa, float)
        W = np.diag(W) if W.ndim == 1 else W
        if W.shape != (NA, NA):
            raise UserError(f"--wa must have {NA} values, got shape {W.shape}")
        Wa_inv = np.linalg.inv(W)
    if np.any(wg2 <= 0) or np.any(np.linalg.eigvalsh(0.5 * (np.linalg.inv(Wa_inv) + np.linalg.inv(Wa_inv).T)) <= 0):
        raise UserError("weights must be positive (definite)")
    return wg2, np.ascontiguousarray(Wa_inv)


@dataclass(frozen=True)
class GridResult:
    """Global objectives (19): ``mean[g, r, n]`` over the grid, gains :data:`GAIN_NAMES`, rows xy/x/y, norms
    1/2/inf; ``n_poses``; ``n_singular`` poses whose ``Hbar_aa`` was pseudo-inverted (momentum gains)."""

    mean: np.ndarray
    n_poses: int
    n_singular: int

    def objective(self, gain: str, rows: str = "xy", norm: str = "2") -> float:
        return float(self.mean[GAIN_NAMES.index(gain), K.ROWS.index(rows), NORM_KEYS.index(norm)])

    def table(self, norm: str = "2") -> dict[str, float]:
        """``{"va_xy": .., "va_x": .., ..., "oa_y": ..}`` for one norm."""
        return {f"{g}_{r}": self.objective(g, r, norm) for g in GAIN_NAMES for r in K.ROWS}


def grid_objectives(p: Biped5Params, n: int = 5, cfg: Biped5Config | None = None, wg: np.ndarray | None = None,
                    wa: np.ndarray | None = None) -> GridResult:
    """All 36 global objectives (19) of one parameter set on the ``n``-per-range key-pose grid."""
    cfg = cfg or load_biped5()
    wg2, Wa_inv = weights(wg, wa)
    return _grid_with(physical(p, cfg.mass_total, cfg.length_total, cfg.hip_width_ratio), pose_grid(cfg, n),
                      wg2, Wa_inv)


def _grid_with(phys: np.ndarray, grid: np.ndarray, wg2: np.ndarray, Wa_inv: np.ndarray) -> GridResult:
    sums = np.zeros((4, 3, 3))
    n_sing = _grid_kernel(phys, grid, wg2, Wa_inv, sums)
    npose = grid.shape[1] ** 7
    return GridResult(sums / npose, npose, int(n_sing))


# --------------------------------------------------------------------------------------------- optimization (18)

@dataclass(frozen=True)
class OptimResult:
    params: Biped5Params
    objective: float
    n_evaluations: int
    seconds: float
    stage_best: dict[str, float]


def _progress(stream, label: str) -> Callable[[int, int, float], None]:
    t0 = time.monotonic()

    def bar(i: int, n: int, best: float) -> None:
        if stream is None:
            return
        frac = min(1.0, i / max(n, 1))
        w = 30
        stream.write(f"\r{label} [{'#' * int(frac * w):<{w}}] {100 * frac:5.1f}% best {best:.6g} "
                     f"{time.monotonic() - t0:6.1f}s")
        stream.flush()

    return bar


@dataclass(frozen=True)
class DesignObjective:
    """One global objective (19) as a pure function of the optimized Table II ratios ``x`` (names ``names``, the
    others 0): what an executor ships to another process (``map_fn`` of :func:`optimize`)."""

    names: tuple[str, ...]
    lo: np.ndarray
    hi: np.ndarray
    grid: np.ndarray
    wg2: np.ndarray
    Wa_inv: np.ndarray
    index: tuple[int, int, int]
    mass_total: float
    length_total: float
    hip_width_ratio: float

    def __call__(self, x: np.ndarray) -> float:
        x = np.clip(np.asarray(x, dtype=float), self.lo, self.hi)
        full = np.zeros(len(PARAM_NAMES))
        full[: len(self.names)] = x
        phys = physical(Biped5Params.from_array(full), self.mass_total, self.length_total, self.hip_width_ratio)
        gi, ri, ni = self.index
        return float(_grid_with(phys, self.grid, self.wg2, self.Wa_inv).mean[gi, ri, ni])


def polish_from(obj: DesignObjective, x0: np.ndarray) -> tuple[float, np.ndarray, int]:
    """A bounded L-BFGS-B ascent of ``obj`` from ``x0``: ``(best value seen, its x, evaluations)`` (one start of the
    multi-start stage; runs where it is sent)."""
    from scipy.optimize import minimize

    best = [-np.inf, np.asarray(x0, dtype=float)]
    count = [0]

    def neg(x: np.ndarray) -> float:
        v = obj(x)
        count[0] += 1
        if v > best[0]:
            best[0], best[1] = v, np.clip(x, obj.lo, obj.hi).copy()
        return -v

    minimize(neg, x0, method="L-BFGS-B", bounds=list(zip(obj.lo, obj.hi)), options={"maxiter": 200, "eps": 1e-7})
    return float(best[0]), best[1], count[0]


def _distinct_best(pts: np.ndarray, vals: np.ndarray, k: int, span: np.ndarray, min_dist: float) -> list[int]:
    """Indices of up to ``k`` best points, each at least ``min_dist`` (in bound-normalized max-norm) from the ones
    taken before it: the starts of the multi-start stage, spread over the basins the grid found."""
    taken: list[int] = []
    for i in np.argsort(-vals):
        if all(np.max(np.abs(pts[i] - pts[j]) / span) >= min_dist for j in taken):
            taken.append(int(i))
            if len(taken) == k:
                break
    return taken


MULTISTART = 8
"""Starts of the multi-start local stage of :func:`optimize` with an executor (distinct basins of the grid)."""


def optimize(gain: str, rows: str = "xy", norm: str = "2", n: int = 3, wg: np.ndarray | None = None,
             wa: np.ndarray | None = None, cfg: Biped5Config | None = None, optimize_inertia: bool = False,
             levels: int = 3, de_maxiter: int = 60, seed: int = 0, progress=sys.stderr,
             map_fn: Callable | None = None) -> OptimResult:
    """Bounded global maximization (18) of one global objective (19) over Table II.

    Three stages: (1) a full ``levels``-per-parameter grid over the bounds (vertices included, since the optimum
    often sits on the bounds); (2) scipy's differential evolution seeded with the best grid points; (3) a
    bounded L-BFGS-B polish from the best point. The result is the best point seen in any stage, so it is never
    beaten by a point of the stage-1 grid. ``optimize_inertia`` adds r_b, r_t, r_s (else they are 0).
    A progress bar goes to ``progress`` (None: silent).

    ``map_fn(f, items) -> list`` (e.g. a Dask cluster's map, ``bruce gains optimize --workers N``): the independent
    evaluations go through it and the search is made more global with the evaluations it buys: the grid in
    parallel, differential evolution with its population evaluated in parallel (``updating="deferred"``), then
    :data:`MULTISTART` L-BFGS-B ascents in parallel from the best distinct grid points and the DE optimum, instead
    of one polish from the best point. Without ``map_fn`` the stages run in this process, as before.
    """
    from scipy.optimize import differential_evolution, minimize

    cfg = cfg or load_biped5()
    if gain not in GAIN_NAMES:
        raise UserError(f"--gain must be one of {', '.join(GAIN_NAMES)}")
    if rows not in K.ROWS:
        raise UserError(f"--rows must be one of {', '.join(K.ROWS)}")
    if norm not in NORM_KEYS:
        raise UserError(f"--norm must be one of {', '.join(NORM_KEYS)}")
    names = PARAM_NAMES if optimize_inertia else PARAM_NAMES[:7]
    lo, hi = cfg.lower(names), cfg.upper(names)
    grid = pose_grid(cfg, n)
    wg2, Wa_inv = weights(wg, wa)
    gi, ri, ni = GAIN_NAMES.index(gain), K.ROWS.index(rows), NORM_KEYS.index(norm)
    t0 = time.monotonic()
    count = [0]
    best = [-np.inf, None]

    def J(x: np.ndarray) -> float:
        x = np.clip(x, lo, hi)
        full = np.zeros(len(PARAM_NAMES))
        full[: len(names)] = x
        phys = physical(Biped5Params.from_array(full), cfg.mass_total, cfg.length_total, cfg.hip_width_ratio)
        v = _grid_with(phys, grid, wg2, Wa_inv).mean[gi, ri, ni]
        count[0] += 1
        if v > best[0]:
            best[0], best[1] = float(v), x.copy()
        return float(v)

    if map_fn is not None:
        obj = DesignObjective(names, lo, hi, grid, wg2, Wa_inv, (gi, ri, ni), cfg.mass_total, cfg.length_total,
                              cfg.hip_width_ratio)
        return _optimize_mapped(obj, gain, rows, norm, levels, de_maxiter, seed, progress, map_fn, t0)
    stages: dict[str, float] = {}
    # stage 1: grid over the bounds
    pts = np.array(list(itertools.product(*[np.linspace(a, b, levels) for a, b in zip(lo, hi)])))
    bar = _progress(progress, f"optimize {gain}_{rows} norm {norm}: grid")
    vals = np.empty(len(pts))
    for i, x in enumerate(pts):
        vals[i] = J(x)
        if i % 16 == 0 or i == len(pts) - 1:
            bar(i + 1, len(pts), best[0])
    stages["grid"] = best[0]
    # stage 2: differential evolution seeded by the best grid points
    popsize = max(15, 2 * len(names))
    order = np.argsort(-vals)
    init = pts[order[:popsize]].copy()
    rng = np.random.default_rng(seed)
    init[popsize // 2:] = lo + rng.random((popsize - popsize // 2, len(names))) * (hi - lo)
    if progress is not None:
        progress.write("\n")
    bar = _progress(progress, f"optimize {gain}_{rows} norm {norm}: DE  ")
    gen = [0]

    def cb(*_a, **_k) -> bool:
        gen[0] += 1
        bar(gen[0], de_maxiter, best[0])
        return False

    differential_evolution(lambda x: -J(x), list(zip(lo, hi)), init=init, maxiter=de_maxiter, tol=1e-8,
                           seed=seed, polish=False, callback=cb, updating="immediate")
    stages["de"] = best[0]
    # stage 3: local polish (bounded)
    minimize(lambda x: -J(x), best[1], method="L-BFGS-B", bounds=list(zip(lo, hi)),
             options={"maxiter": 200, "eps": 1e-7})
    stages["polish"] = best[0]
    if progress is not None:
        bar(1, 1, best[0])
        progress.write("\n")
        progress.flush()
    full = np.zeros(len(PARAM_NAMES))
    full[: len(names)] = best[1]
    return OptimResult(Biped5Params.from_array(full), best[0], count[0], time.monotonic() - t0, stages)


def _optimize_mapped(obj: DesignObjective, gain: str, rows: str, norm: str, levels: int, de_maxiter: int, seed: int,
                     progress, map_fn: Callable, t0: float) -> OptimResult:
    """:func:`optimize` with every batch of independent evaluations through ``map_fn`` (see its docstring)."""
    from scipy.optimize import differential_evolution

    lo, hi = obj.lo, obj.hi
    label = f"optimize {gain}_{rows} norm {norm}"
    stages: dict[str, float] = {}
    pts = np.array(list(itertools.product(*[np.linspace(a, b, levels) for a, b in zip(lo, hi)])))
    _progress(progress, f"{label}: grid ({len(pts)} in parallel)")(0, 1, -np.inf)
    vals = np.array(map_fn(obj, list(pts)), dtype=float)
    count = len(pts)
    k = int(np.argmax(vals))
    best_v, best_x = float(vals[k]), pts[k].copy()
    stages["grid"] = best_v
    _progress(progress, f"{label}: grid ({len(pts)} in parallel)")(1, 1, best_v)
    # stage 2: DE, its population evaluated through map_fn
    popsize = max(15, 2 * len(lo))
    order = np.argsort(-vals)
    init = pts[order[:popsize]].copy()
    rng = np.random.default_rng(seed)
    init[popsize // 2:] = lo + rng.random((popsize - popsize // 2, len(lo))) * (hi - lo)
    if progress is not None:
        progress.write("\n")
    bar = _progress(progress, f"{label}: DE  ")
    gen = [0]

    def cb(*_a, **_k) -> bool:
        gen[0] += 1
        bar(gen[0], de_maxiter, best_v)
        return False

    de = differential_evolution(_Neg(obj), list(zip(lo, hi)), init=init, maxiter=de_maxiter, tol=1e-8, seed=seed,
                                polish=False, callback=cb, updating="deferred",
                                workers=lambda f, xs: map_fn(f, list(xs)))
    count += int(de.nfev)
    if -de.fun > best_v:
        best_v, best_x = float(-de.fun), np.clip(de.x, lo, hi)
    stages["de"] = best_v
    # stage 3: multi-start local ascents in parallel from distinct good grid points and the DE optimum
    starts = [pts[i] for i in _distinct_best(pts, vals, MULTISTART - 1, hi - lo, 0.5 / max(levels - 1, 1))]
    starts.insert(0, best_x)
    if progress is not None:
        progress.write("\n")
    _progress(progress, f"{label}: {len(starts)} local ascents in parallel")(0, 1, best_v)
    for v, x, c in map_fn(functools.partial(polish_from, obj), starts):
        count += c
        if v > best_v:
            best_v, best_x = v, x
    stages["multistart"] = best_v
    if progress is not None:
        _progress(progress, f"{label}: {len(starts)} local ascents in parallel")(1, 1, best_v)
        progress.write("\n")
        progress.flush()
    full = np.zeros(len(PARAM_NAMES))
    full[: len(lo)] = best_x
    return OptimResult(Biped5Params.from_array(full), best_v, count, time.monotonic() - t0, stages)


@dataclass(frozen=True)
class _Neg:
    """``-obj(x)`` as a picklable callable (DE minimizes)."""

    obj: DesignObjective

    def __call__(self, x: np.ndarray) -> float:
        return -self.obj(x)


def baseline_params() -> Biped5Params:
    """The centre of Table II's bounds (point masses): a neutral parameter set for demos and benchmarks."""
    cfg = load_biped5()
    x = 0.5 * (cfg.lower() + cfg.upper())
    x[7:] = 0.0
    return Biped5Params.from_array(x)


__all__ = ["Biped5Params", "Biped5Config", "GridResult", "OptimResult", "DesignObjective", "polish_from", "load_biped5", "parse_params",
           "physical", "augmented_inertia", "stick_points", "pose_grid", "grid_objectives", "optimize",
           "baseline_params", "weights"]
