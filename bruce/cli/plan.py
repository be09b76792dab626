"""``bruce plan``: nominal DCM gait, viability (capturability) bounds, and one footstep-QP solve on a given state.

Defaults come from a gait set of ``config/gait.toml`` (``--gait``, ``--gait-file``); every value can be overridden on
the command line. Robot/heading frame (x forward, y left), SI units. "left"/"right" name a gait cycle that starts in
that stance (dissertation conventions, see :mod:`bruce.control.dcm.nominal`).
"""

from __future__ import annotations

import argparse
import math
from typing import Any

from bruce.cli.common import add_json_flag, finite_float, float_list, positive_float, print_json
from bruce.errors import UserError


def _nonneg(text: str) -> float:
    v = finite_float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0: {text!r}")
    return v


def _steps(text: str) -> float:
    if text.strip().lower() in ("inf", "infinity", "oo"):
        return math.inf
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer or 'inf', got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1 or 'inf', got {text!r}")
    return float(v)


def add_gait_args(p: argparse.ArgumentParser, default_set: str) -> None:
    p.add_argument("--gait", default=default_set, metavar="SET",
                   help=f"gait parameter set in the gait TOML (default {default_set})")
    p.add_argument("--gait-file", default=None, metavar="FILE", help="gait TOML file (default config/gait.toml)")
    p.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override one gait key, e.g. --set T_g=0.02 --set L_x=-0.4,0.4 (repeatable)")


def parse_overrides(items: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for it in items:
        if "=" not in it:
            raise UserError(f"--set expects KEY=VALUE, got {it!r}")
        k, v = it.split("=", 1)
        k = k.strip()
        try:
            vals = [float(x) for x in v.split(",")]
        except ValueError:
            raise UserError(f"--set {k}: not a number or list of numbers: {v!r}") from None
        out[k] = tuple(vals) if len(vals) > 1 else vals[0]
    return out


def gait_from_args(args: argparse.Namespace, **cli: Any):
    """Load ``args.gait`` from ``args.gait_file``, apply ``--set`` overrides, then the given CLI values."""
    from bruce.control.dcm.params import load_gait

    ov = parse_overrides(args.overrides)
    ov.update({k: v for k, v in cli.items() if v is not None})
    return load_gait(args.gait, args.gait_file, **ov)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="DCM planning: nominal gait, viability bounds, footstep QP (--json)",
                       description=__doc__)
    p.set_defaults(_parser=p)
    s = p.add_subparsers(dest="plan_cmd", metavar="<subcommand>", parser_class=type(p))

    n = s.add_parser("nominal", help="nominal gait lengths L, DCM offsets b, CoM velocities (eqs 3.51-3.73)",
                     description="Nominal periodic gait (dissertation 3.3.2). Output in the robot frame: L = step "
                     "from the cycle's stance foot to the next foothold, b = initial DCM offset, cdot = initial CoM "
                     "velocity, for cycles starting in left and right stance.")
    add_gait_args(n, "bruce.walk")
    n.add_argument("--com-height", type=positive_float, help="CoM height [m] (> 0)")
    n.add_argument("--ts", type=positive_float, help="stance duration T_s [s] (> 0)")
    n.add_argument("--tf", type=_nonneg, help="flight duration T_f [s] (>= 0)")
    n.add_argument("--vx", type=finite_float, default=0.0, help="average forward velocity [m/s]")
    n.add_argument("--vy", type=finite_float, default=0.0, help="average lateral velocity [m/s]")
    n.add_argument("--dy", type=finite_float, help="lateral footstep clearance d_y [m] (negative: dancing)")
    n.add_argument("--dx", type=finite_float, help="longitudinal footstep clearance d_x [m]")
    add_json_flag(n)
    n.set_defaults(func=cmd_nominal)

    v = s.add_parser("viability", help="M-step / infinite-step capturability bounds of the DCM offset (3.74-3.92)",
                     description="Capturability bounds of the initial DCM offset (dissertation 3.3.3) for cycles "
                     "starting in left/right stance. --steps counts single steps (the dissertation's lateral index M "
                     "counts pairs: its gamma_y,M is --steps 2M). Uses the corrected (3.92), see "
                     "bruce.control.dcm.viability.")
    add_gait_args(v, "bruce.walk")
    v.add_argument("--com-height", type=positive_float, help="CoM height [m] (> 0)")
    v.add_argument("--ts-min", type=positive_float, help="minimum stance duration [s] (> 0)")
    v.add_argument("--lx-min", type=finite_float, help="minimum longitudinal step [m]")
    v.add_argument("--lx-max", type=finite_float, help="maximum longitudinal step [m]")
    v.add_argument("--ly-left", type=float_list(2, "--ly-left"), metavar="MIN,MAX",
                   help="lateral step limits from a left stance foot [m]")
    v.add_argument("--ly-right", type=float_list(2, "--ly-right"), metavar="MIN,MAX",
                   help="lateral step limits from a right stance foot [m]")
    v.add_argument("--steps", type=_steps, default=math.inf, metavar="M|inf", help="number of steps (default inf)")
    add_json_flag(v)
    v.set_defaults(func=cmd_viability)

    q = s.add_parser("step", help="one footstep-QP solve on a given state (plan + constraint residuals)",
                     description="Solve the footstep QP once for a stance-phase state (world = heading frame, the "
                     "stance foot at --stance-foot) and print the plan and the largest violation of each constraint.")
    add_gait_args(q, "bruce.walk")
    q.add_argument("--stance", choices=("left", "right"), default="left", help="current stance leg")
    q.add_argument("--stance-foot", type=float_list(2, "--stance-foot"), default=None, metavar="X,Y",
                   help="stance foot xy [m] (default 0,0)")
    q.add_argument("--tau", type=_nonneg, default=0.0, help="time since the stance began [s]")
    q.add_argument("--dcm", type=float_list(2, "--dcm"), default=None, metavar="X,Y",
                   help="measured DCM xy [m] (default: nominal)")
    q.add_argument("--com", type=float_list(2, "--com"), default=None, metavar="X,Y", help="CoM xy [m]")
    q.add_argument("--comv", type=float_list(2, "--comv"), default=None, metavar="VX,VY", help="CoM velocity [m/s]")
    q.add_argument("--vx", type=finite_float, default=0.0, help="commanded forward velocity [m/s]")
    q.add_argument("--vy", type=finite_float, default=0.0, help="commanded lateral velocity [m/s]")
    q.add_argument("--yaw-rate", type=finite_float, default=0.0, help="commanded yaw rate [rad/s]")
    q.add_argument("--yaw", type=finite_float, default=0.0, help="current heading [rad]")
    q.add_argument("--preview", type=int, default=None, help="preview steps N (default from the gait set)")
    q.add_argument("--fixed-timing", action="store_true", help="do not optimize the stance/flight durations")
    add_json_flag(q)
    q.set_defaults(func=cmd_step)


def cmd_nominal(args: argparse.Namespace) -> int:
    from bruce.control.dcm.nominal import nominal_gait
    from bruce.control.dcm.params import G, load_gait_table, resolve_set

    d = resolve_set(load_gait_table(args.gait_file), args.gait, 0)
    d.update(parse_overrides(args.overrides))
    h = args.com_height if args.com_height is not None else float(d["com_height"])
    ts = args.ts if args.ts is not None else float(d["T_s"])
    tf = args.tf if args.tf is not None else float(d["T_f"])
    dy = args.dy if args.dy is not None else float(d["d_y"])
    dx = args.dx if args.dx is not None else float(d.get("d_x", 0.0))
    if not (h > 0 and ts > 0 and tf >= 0):
        raise UserError(f"need com height > 0, T_s > 0, T_f >= 0 (got {h}, {ts}, {tf})")
    g = nominal_gait(math.sqrt(G / h), ts, tf, args.vx, args.vy, dy, dx)
    out = g.as_dict()
    if args.json:
        print_json(out)
    else:
        print(f"nominal gait {args.gait}: omega {g.omega:.4f} 1/s (CoM height {h:g} m), stance T_s {ts:g} s, "
              f"flight T_f {tf:g} s, at vx {args.vx:+g} m/s, vy {args.vy:+g} m/s")
        for leg in ("left", "right"):
            print(f"  {leg:>5} stance: step L {_xy(out['L'][leg])} m, DCM offset b {_xy(out['b'][leg])} m, "
                  f"lift-off CoM velocity {_xy(out['cdot'][leg])} m/s")
    return 0


def cmd_viability(args: argparse.Namespace) -> int:
    from bruce.control.dcm.params import G, load_gait_table, resolve_set
    from bruce.control.dcm.viability import capture_bounds

    d = resolve_set(load_gait_table(args.gait_file), args.gait, 0)
    d.update(parse_overrides(args.overrides))
    h = args.com_height if args.com_height is not None else float(d["com_height"])
    ts = args.ts_min if args.ts_min is not None else float(d["T_s_min"])
    lx = (args.lx_min if args.lx_min is not None else float(d["L_x"][0]),
          args.lx_max if args.lx_max is not None else float(d["L_x"][1]))
    lyl = tuple(args.ly_left) if args.ly_left is not None else tuple(float(x) for x in d["L_y_left"])
    lyr = tuple(args.ly_right) if args.ly_right is not None else tuple(float(x) for x in d["L_y_right"])
    if not (h > 0 and ts > 0):
        raise UserError(f"need com height > 0 and T_s,min > 0 (got {h}, {ts})")
    for name, (lo, hi) in (("--lx-min/--lx-max", lx), ("--ly-left", lyl), ("--ly-right", lyr)):
        if lo > hi:
            raise UserError(f"{name}: min {lo} > max {hi}")
    out = capture_bounds(math.sqrt(G / h), ts, lx, lyl, lyr, args.steps)
    if args.json:
        print_json(out)
    else:
        for k, v in out.items():
            print(f"{k:>12} = {v:+.6f} m")
    return 0


def cmd_step(args: argparse.Namespace) -> int:
    import numpy as np

    from bruce.control.dcm.footstep_qp import FootstepPlanner, constraint_residuals
    from bruce.control.dcm.nominal import nominal_gait

    g = gait_from_args(args)
    leg = "l" if args.stance == "left" else "r"
    p0 = np.zeros(2) if args.stance_foot is None else np.asarray(args.stance_foot)
    nom = nominal_gait(g.omega, g.T_s, g.T_f, args.vx, args.vy, g.d_y, g.d_x)
    xi = p0 + nom.b[leg] * math.exp(g.omega * args.tau) if args.dcm is None else np.asarray(args.dcm)
    if args.preview is not None and args.preview < 1:
        raise UserError(f"--preview must be >= 1, got {args.preview}")
    pl = FootstepPlanner(g, preview=args.preview, fixed_timing=args.fixed_timing)
    c = None if args.com is None else np.asarray(args.com)
    cd = None if args.comv is None else np.asarray(args.comv)
    plan = pl.update(args.tau, leg, p0, xi, args.yaw, (args.vx, args.vy, args.yaw_rate), c, cd)
    cd1 = None
    if g.T_f_max > 0:
        if c is not None and cd is not None:
            rem = max(g.T_s - args.tau, 0.0)
            cd1 = g.omega * math.sinh(g.omega * rem) * (c - p0) + math.cosh(g.omega * rem) * cd
        else:
            cd1 = nom.cd["r" if leg == "l" else "l"]
    res = constraint_residuals(plan, g, xi, p0, args.tau, (args.vx, args.vy, args.yaw_rate), cd1,
                               args.fixed_timing)
    out = {"status": plan.status, "osqp_status": plan.osqp_status, "iterations": plan.iterations,
           "footholds": plan.footholds, "dcm_offsets": plan.dcm_offsets, "dcm_offsets_nom": plan.dcm_offsets_nom,
           "T_s": plan.T_s, "T_f": plan.T_f, "T_remaining": plan.T_remaining, "residuals": res}
    if args.json:
        print_json(out)
    else:
        print(f"step plan from tau {args.tau:g} s on the {args.stance} foot: {plan.status} (OSQP "
              f"{plan.osqp_status}, {plan.iterations} iterations); stance T_s {plan.T_s:.3f} s, flight T_f "
              f"{plan.T_f:.3f} s, remaining {plan.T_remaining:.3f} s")
        for k, (p, b_, bn) in enumerate(zip(plan.footholds, plan.dcm_offsets, plan.dcm_offsets_nom)):
            print(f"  step {k + 1}: foothold {_xy(p)} m, DCM offset {_xy(b_)} m (nominal {_xy(bn)} m)")
        print("  largest constraint violations: " + ", ".join(f"{k} {v:.1e}" for k, v in res.items()))
    return 0 if plan.status == "solved" else 1


def _xy(v: Any) -> str:
    """A planar vector for a person: ``(+0.000, -0.130)``."""
    return "(" + ", ".join(f"{float(x):+.3f}" for x in v) + ")"
