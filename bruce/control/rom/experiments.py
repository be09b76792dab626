"""Push-recovery experiments on the reduced-order model: one push, the simulated force region (bisection per
direction) and the theoretical force boundary (dissertation 3.109-3.110 with the viability kernel of figure 3.5).

World = heading frame here (the walker goes straight along +x). Angles in degrees, 0 = +x, 90 = +y; forces [N].
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from bruce.control.dcm.nominal import nominal_gait
from bruce.control.dcm.params import GaitParams
from bruce.control.dcm.viability import viability_kernel
from bruce.control.rom.sim import Push, RomResult, simulate
from bruce.errors import ConfigError, UserError


@dataclass(frozen=True)
class Experiment:
    """The push-test setup (``[rom.experiment]`` of ``config/gait.toml``)."""

    velocity: tuple[float, float] = (0.3, 0.0)
    dt: float = 0.002
    push_time: float = 1.6
    push_duration: float = 0.1
    duration: float = 5.0
    fall_factor: float = 2.0
    recovery_tol: float = 0.01

    @staticmethod
    def from_table(d: dict[str, Any]) -> "Experiment":
        e = Experiment()
        kw: dict[str, Any] = {}
        for k, v in d.items():
            if not hasattr(e, k):
                raise ConfigError(f"experiment: unknown key '{k}'")
            kw[k] = tuple(float(x) for x in v) if k == "velocity" else float(v)
        out = Experiment(**{**e.__dict__, **kw})
        out.validate()
        return out

    def validate(self) -> None:
        if not (self.dt > 0 and self.duration > 0 and self.push_duration >= 0 and self.push_time >= 0):
            raise UserError("experiment: dt and duration must be > 0, push time and duration >= 0")
        if not (self.fall_factor > 1 and self.recovery_tol > 0):
            raise UserError("experiment: fall_factor must be > 1 and recovery_tol > 0")


def _unit(angle_deg: float) -> np.ndarray:
    a = math.radians(angle_deg)
    return np.array([math.cos(a), math.sin(a)])


def run_push(params: GaitParams, exp: Experiment, force: float, angle_deg: float, preview: int | None = None,
             fixed_timing: bool = False, duration: float | None = None,
             stop_when_recovered: bool = False) -> RomResult:
    """Simulate one push of magnitude ``force`` [N] in direction ``angle_deg``."""
    push = Push(force * _unit(angle_deg), exp.push_time, exp.push_duration)
    return simulate(params, exp.velocity, push, duration if duration is not None else exp.duration, exp.dt,
                    preview=preview, fixed_timing=fixed_timing, fall_factor=exp.fall_factor,
                    stop_when_recovered=stop_when_recovered, recovery_tol=exp.recovery_tol)


def summarize(res: RomResult, exp: Experiment) -> dict[str, Any]:
    """JSON-ready summary: survived, steps after the push, max DCM offset, recovery time, timing extremes."""
    t_push = exp.push_time
    after = res.t >= t_push
    off = np.linalg.norm(res.xi - res.p, axis=1)
    steps_after = [s for s in res.steps if s["t"] >= t_push]
    rec = recovery_time(res, exp)
    ts_stance = res.T_s[after & ~res.flight] if np.any(after & ~res.flight) else res.T_s[after]
    return {
        "survived": not res.fell,
        "t_fell": res.t_fell,
        "steps": len(steps_after),
        "max_dcm_offset": float(np.max(off[after])) if np.any(after) else 0.0,
        "recovery_time": rec,
        "min_T_s": float(np.min(ts_stance)) if ts_stance.size else None,
        "min_T_f_after_push": float(np.min(res.T_f[after])) if np.any(after) else None,
        "qp_solves": res.solve_count,
        "qp_failures": res.fail_count,
        "fall_threshold": res.fall_threshold.tolist(),
    }


def recovery_time(res: RomResult, exp: Experiment) -> float | None:
    """Time from the end of the push to the first touchdown after which every touchdown has its DCM offset and step
    length within ``exp.recovery_tol`` of nominal (``None`` if that never happens, or the walker fell)."""
    if res.fell:
        return None
    t_end = exp.push_time + exp.push_duration
    nb, nL = res.nominal["b"], res.nominal["L"]
    other = {"l": "r", "r": "l"}
    ok = [bool(np.all(np.abs(s["b"] - np.array(nb[s["leg"]])) < exp.recovery_tol)
               and np.all(np.abs(s["L"] - np.array(nL[other[s["leg"]]])) < exp.recovery_tol)) for s in res.steps]
    t_rec = None
    for s, good in zip(reversed(res.steps), reversed(ok)):
        if s["t"] < t_end or not good:
            break
        t_rec = s["t"]
    return None if t_rec is None else float(t_rec - t_end)


def theory_max_force(params: GaitParams, exp: Experiment, angle_deg: float, fixed_timing: bool) -> float:
    """Largest push magnitude [N] whose end-of-stance DCM (3.109-3.110) stays in the viability kernel (figure 3.5).

    The walker starts in right stance at t = 0; the push falls at ``t1`` into a stance of leg ``leg`` starting on the
    nominal DCM offset. The stance lasts the nominal ``T_s`` with fixed timing, ``T_s_min`` (at least the push end)
    with optimized timing. The kernel uses the same stance duration in its offset bounds. ``nan`` if the push does not
    lie inside one stance phase.
    """
    om, m = params.omega, params.mass
    T = params.T_s + params.T_f
    k = int(math.floor(exp.push_time / T + 1e-12))
    leg = "r" if k % 2 == 0 else "l"
    t1 = exp.push_time - k * T
    t2 = t1 + exp.push_duration
    if t2 > params.T_s + 1e-12:
        return float("nan")
    Ts = params.T_s if fixed_timing else max(params.T_s_min, t2)
    nom = nominal_gait(om, params.T_s, params.T_f, exp.velocity[0], exp.velocity[1], params.d_y, params.d_x)
    a = nom.b[leg] * math.exp(om * Ts)                  # free response, relative to the stance foot
    d = math.exp(om * (Ts - t2)) * (math.exp(om * exp.push_duration) - 1.0) / (om * om * m) * _unit(angle_deg)
    lo, hi = viability_kernel(om, Ts, leg, params.L_x, params.L_y_left, params.L_y_right)
    if np.any(a < lo) or np.any(a > hi):
        return 0.0
    f = math.inf
    for i in range(2):
        if d[i] > 1e-15:
            f = min(f, (hi[i] - a[i]) / d[i])
        elif d[i] < -1e-15:
            f = min(f, (lo[i] - a[i]) / d[i])
    return float(f)


def sim_max_force(params: GaitParams, exp: Experiment, angle_deg: float, preview: int | None = None,
                  fixed_timing: bool = False, tol: float = 1.0, f_start: float | None = None,
                  max_iter: int = 40) -> float:
    """Largest survived push magnitude [N] in ``angle_deg`` by bisection to ``tol`` [N]."""
    def survives(f: float) -> bool:
        return not run_push(params, exp, f, angle_deg, preview, fixed_timing, stop_when_recovered=True).fell

    hi = f_start if f_start and f_start > 0 else 100.0
    lo = 0.0
    it = 0
    while survives(hi):
        lo, hi = hi, 2.0 * hi
        it += 1
        if it > 20:
            return math.inf
    while hi - lo > tol and it < max_iter:
        mid = 0.5 * (lo + hi)
        if survives(mid):
            lo = mid
        else:
            hi = mid
        it += 1
    return lo


def direction_max_force(params: GaitParams, exp: Experiment, preview: int | None, fixed_timing: bool, tol: float,
                        angle_deg: float) -> tuple[float, float]:
    """``(simulated, theoretical)`` largest survived force [N] in one direction: one independent evaluation of
    :func:`force_region` (module level, so that an executor can ship it to another process)."""
    ft = theory_max_force(params, exp, angle_deg, fixed_timing)
    start = 1.2 * ft if math.isfinite(ft) and ft > 0 else None
    return sim_max_force(params, exp, angle_deg, preview, fixed_timing, tol, start), ft


def force_region(params: GaitParams, exp: Experiment, angles: int = 16, preview: int | None = None,
                 fixed_timing: bool = False, tol: float = 1.0,
                 progress: Callable[[int, int], None] | None = None,
                 map_fn: Callable[[Callable[[float], Any], list[float]], list[Any]] | None = None) -> dict[str, Any]:
    """Simulated and theoretical maximum force for ``angles`` evenly spaced push directions (figure 3.6).

    ``map_fn(f, items)``: how the directions (independent) are evaluated, e.g. on a Dask cluster (``bruce rom region
    --workers N``); default in this process, one after the other. ``progress(i, n)`` after each direction (with a
    ``map_fn``: once, at the end)."""
    angs = [360.0 * i / angles for i in range(angles)]
    one = functools.partial(direction_max_force, params, exp, preview, fixed_timing, tol)
    if map_fn is None:
        res = []
        for i, a in enumerate(angs):
            res.append(one(a))
            if progress is not None:
                progress(i + 1, angles)
    else:
        res = list(map_fn(one, angs))
        if progress is not None:
            progress(angles, angles)
    return {"angles_deg": angs, "max_force_sim": [r[0] for r in res], "max_force_theory": [r[1] for r in res]}
