"""Reduced-order push-recovery simulator (dissertation section 3.5): LIP in stance, ballistic model in flight, the
footstep planner in the loop at a fixed re-planning period.

World frame, xy only, SI units. The CoM state is propagated exactly in closed form between planner ticks
(:mod:`bruce.control.dcm.lip`); phase changes (lift-off at the planned ``T_s``, touchdown at the planned ``T_f``) and the
start/end of the push are handled as events inside a tick, so nothing depends on the tick grid except the plan's
zero-order hold. The walker starts at t = 0 in right stance on the nominal periodic gait with its right foot at
``(0, -d_y/2)`` (the push of the dissertation at t = 1.6 s then falls in left stance).

"Fell" (documented definition): at some tick the DCM offset from the current stance foot (in flight: the foot that
lifted off), on either heading-frame axis, exceeds ``fall_factor * (max|L| + max|b_inf|)`` where ``max|L|`` is the
largest step-limit magnitude on that axis and ``max|b_inf|`` the largest infinite-step capturability bound on that axis
(:func:`bruce.control.dcm.viability.capture_bounds` at ``T_s_min``). A viable state never exceeds
``max|L| + max|b_inf|`` (the planned DCM at touchdown stays in the kernel of figure 3.5), while a state outside the
kernel diverges like ``exp(omega t)``, so the factor (2 by default) only changes the time at which a fall is declared.
The run stops at the fall.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from bruce.control.dcm.footstep_qp import OTHER, FootstepPlanner
from bruce.control.dcm.lip import dcm, flight_step, lip_step
from bruce.control.dcm.nominal import nominal_gait, nominal_state
from bruce.control.dcm.params import GaitParams
from bruce.control.dcm.viability import capture_bounds


@dataclass(frozen=True)
class Push:
    """A constant force ``force`` [N] (world xy) on the CoM during ``[t_start, t_start + duration)`` [s]."""

    force: np.ndarray
    t_start: float
    duration: float

    def accel(self, t: float, mass: float) -> np.ndarray | None:
        return self.force / mass if self.t_start <= t < self.t_start + self.duration else None


@dataclass
class RomResult:
    """Time series (one row per planner tick) and the step log of one run."""

    t: np.ndarray
    c: np.ndarray
    cd: np.ndarray
    xi: np.ndarray
    p: np.ndarray
    leg: np.ndarray            # 0 right stance, 1 left stance (the leg of the current cycle)
    flight: np.ndarray
    T_s: np.ndarray
    T_f: np.ndarray
    status: list[str]
    steps: list[dict]          # touchdowns: {"t", "leg", "p", "b", "L"}
    fell: bool
    t_fell: float | None
    fall_threshold: np.ndarray
    fail_count: int
    solve_count: int
    nominal: dict = field(default_factory=dict)


def fall_threshold(params: GaitParams, factor: float) -> np.ndarray:
    """Per-axis DCM-offset magnitude beyond which the walker is declared fallen (module docstring)."""
    b = capture_bounds(params.omega, params.T_s_min, params.L_x, params.L_y_left, params.L_y_right)
    Lx = max(abs(params.L_x[0]), abs(params.L_x[1]))
    Ly = max(abs(v) for v in params.L_y_left + params.L_y_right)
    bx = max(abs(b["x_max"]), abs(b["x_min"]))
    by = max(abs(b[k]) for k in ("y_max_left", "y_min_left", "y_max_right", "y_min_right"))
    return factor * np.array([Lx + bx, Ly + by])


def simulate(params: GaitParams, velocity: tuple[float, float] = (0.0, 0.0), push: Push | None = None,
             duration: float = 5.0, dt: float = 0.002, preview: int | None = None, fixed_timing: bool = False,
             fall_factor: float = 2.0, stop_when_recovered: bool = False, recovery_tol: float = 0.01,
             planner: FootstepPlanner | None = None) -> RomResult:
    """Run the reduced-order model with the footstep planner in the loop; see the module docstring.

    ``stop_when_recovered``: end the run early (as survived) once, after the push, three consecutive touchdowns have
    a DCM offset and step length within ``recovery_tol`` of nominal (used by the force-region bisection).
    """
    om = params.omega
    mass = params.mass
    vx, vy = float(velocity[0]), float(velocity[1])
    nom = nominal_gait(om, params.T_s, params.T_f, vx, vy, params.d_y, params.d_x)
    pl = planner if planner is not None else FootstepPlanner(params, preview=preview, fixed_timing=fixed_timing)
    leg = "r"
    p = np.array([0.0, -params.d_y / 2.0])
    c, cd = nominal_state(nom, leg, p)
    pl.start_step(leg, p)
    thr = fall_threshold(params, fall_factor)
    n = int(math.floor(duration / dt + 1e-9)) + 1
    T = np.empty(n)
    C = np.empty((n, 2))
    CD = np.empty((n, 2))
    XI = np.empty((n, 2))
    PP = np.empty((n, 2))
    LEG = np.empty(n, dtype=np.int8)
    FL = np.zeros(n, dtype=bool)
    TS = np.empty(n)
    TF = np.empty(n)
    status: list[str] = []
    steps: list[dict] = []
    flight = False
    t_phase = 0.0
    fell, t_fell = False, None
    cmd = (vx, vy, 0.0)
    push_end = push.t_start + push.duration if push is not None else -1.0
    good_streak = 0
    k_end = n
    for k in range(n):
        t = k * dt
        xi = dcm(c, cd, om)
        plan = pl.update(t_phase, leg, p, xi, 0.0, cmd, c, cd, flight)
        T[k], C[k], CD[k], XI[k], PP[k] = t, c, cd, xi, p
        LEG[k], FL[k], TS[k], TF[k] = (1 if leg == "l" else 0), flight, plan.T_s, plan.T_f
        status.append(plan.status)
        if np.any(np.abs(xi - p) > thr):
            fell, t_fell, k_end = True, t, k + 1
            break
        if stop_when_recovered and push is not None and t > push_end and good_streak >= 3:
            k_end = k + 1
            break
        # ---- integrate [t, t + dt] exactly, with events ----
        t_left = dt
        tt = t
        while t_left > 1e-12:
            h = t_left
            if push is not None:
                for te in (push.t_start, push_end):
                    if tt < te - 1e-12 and te - tt < h:
                        h = te - tt
            t_end_phase = (plan.T_f if flight else plan.T_s) - t_phase
            event = t_end_phase <= h + 1e-12
            if event:
                h = max(t_end_phase, 0.0)
            a = push.accel(tt + 0.5 * h, mass) if push is not None else None   # midpoint: robust to round-off
            if flight:
                c, cd = flight_step(c, cd, h, a)
            else:
                c, cd = lip_step(c, cd, p, om, h, a)
            tt += h
            t_left -= h
            t_phase += h
            if event:
                if not flight and plan.T_f > 1e-9:
                    flight, t_phase = True, 0.0          # the stance plan's T_f holds until the next tick
                else:
                    p_new = plan.footholds[0].copy()
                    new_leg = OTHER[leg]
                    xi_td = dcm(c, cd, om)
                    b = xi_td - p_new
                    L = p_new - p
                    steps.append({"t": tt, "leg": new_leg, "p": p_new, "b": b, "L": L})
                    if push is not None and tt > push_end:
                        ok = (np.all(np.abs(b - nom.b[new_leg]) < recovery_tol)
                              and np.all(np.abs(L - nom.L[leg]) < recovery_tol))
                        good_streak = good_streak + 1 if ok else 0
                    leg, p, flight, t_phase = new_leg, p_new, False, 0.0
                    pl.touchdown(p)
                    plan = pl.plan                         # nominal plan of the new step until the next tick
                    assert plan is not None
    sl = slice(0, k_end)
    return RomResult(T[sl], C[sl], CD[sl], XI[sl], PP[sl], LEG[sl], FL[sl], TS[sl], TF[sl], status[:k_end], steps,
                     fell, t_fell, thr, pl.fail_count, pl.solve_count,
                     {"L": {k: v.tolist() for k, v in nom.L.items()}, "b": {k: v.tolist() for k, v in nom.b.items()},
                      "cd": {k: v.tolist() for k, v in nom.cd.items()}})
