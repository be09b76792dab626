"""``bruce gains``: generalized balance gains, the 5-link biped's global objectives and design optimization,
the gain-ellipse figure, and BRUCE's gains in a pose."""

from __future__ import annotations

import argparse
import os
import sys

from bruce.cli.campaign import add_engine_args, engine_map
from bruce.cli.common import add_json_flag, floats, output_file, print_json, require
from bruce.errors import UserError

GAINS = ("va", "wa", "ma", "oa")
ROWS = ("xy", "x", "y")
NORMS = ("1", "2", "inf")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("gains", help="generalized balance gains and design optimization (--json, plots)",
                       description="Balance capability (DeHart, Gorbet & Kulic): generalized velocity/momentum "
                       "gains, weighted induced norms, the 3D 5-link biped's design optimization, and BRUCE's gains "
                       "with a stance foot as the passive contact.")
    p.set_defaults(_parser=p)
    s = p.add_subparsers(dest="gains_cmd", metavar="<command>", parser_class=type(p))

    b = s.add_parser("biped5", help="global objectives (19) of one 5-link biped parameter set",
                     description="Mean over the key-pose grid (23) of the induced norm of each horizontal gain "
                     "{va, wa, ma, oa} x rows {xy, x, y}; keys like ma_xy.")
    _add_params(b, required=True)
    _add_objective_options(b, grid_default=5)
    add_json_flag(b)
    b.set_defaults(func=_cmd_biped5)

    o = s.add_parser("optimize", help="optimal 5-link biped parameters within Table II (18)",
                     description="Bounded global maximization of one global objective: a grid over the bounds "
                     "(vertices included), differential evolution seeded from it, and an L-BFGS-B polish. "
                     "Progress bar on stderr.")
    o.add_argument("--gain", required=True, choices=GAINS)
    o.add_argument("--rows", default="xy", choices=ROWS)
    _add_objective_options(o, grid_default=3)
    o.add_argument("--levels", type=int, default=3, help="grid levels per parameter in stage 1 (default 3)")
    o.add_argument("--maxiter", type=int, default=60, help="differential-evolution generations (default 60)")
    o.add_argument("--inertia", action="store_true", help="also optimize the radii of gyration rb, rt, rs")
    o.add_argument("--seed", type=int, default=0)
    o.add_argument("--quiet", action="store_true", help="no progress bar")
    add_engine_args(o, "parallel grid and DE population, and a multi-start local stage; default: in this process")
    add_json_flag(o)
    o.set_defaults(func=_cmd_optimize)

    pl = s.add_parser("plot", help="gain ellipses through a swing phase (the paper's figure 4)")
    _add_params(pl, required=True)
    pl.add_argument("--out", type=output_file, required=True, help="output image file (e.g. gains.png)")
    pl.add_argument("--poses", type=int, default=5, help="number of poses through the swing phase (default 5)")
    add_json_flag(pl)
    pl.set_defaults(func=_cmd_plot)

    r = s.add_parser("bruce", help="BRUCE's gains in a pose, each stance foot as the passive contact",
                     description="Horizontal velocity/momentum gains of BRUCE (pinocchio model) with the mid-foot "
                     "point of a stance foot as a passive spherical contact; all 10 leg joints actuated.")
    g = r.add_mutually_exclusive_group()
    g.add_argument("--pose", help="named pose: stand, straight, or one of config/gains.toml [bruce.poses]")
    g.add_argument("--q", help="joint angles (DH, rad): 5 (both legs) or 10 (right then left) comma-separated")
    r.add_argument("--quat", help="base orientation quaternion x,y,z,w (default identity)")
    r.add_argument("--stance", choices=("right", "left", "both"), default="both",
                   help="stance foot (the passive contact): right, left or both in turn (default both); the same "
                   "leg names as bruce model --leg and bruce plan --stance")
    add_json_flag(r)
    r.set_defaults(func=_cmd_bruce)


def _add_params(p: argparse.ArgumentParser, required: bool) -> None:
    p.add_argument("--params", required=required,
                   help="mb=..,lb=..,mt=..,lt=..,cb=..,ct=..,cs=..[,rb=..,rt=..,rs=..] (Table II ratios), or "
                   "'baseline' (centre of the bounds)")


def _add_objective_options(p: argparse.ArgumentParser, grid_default: int) -> None:
    p.add_argument("--grid", type=int, default=grid_default,
                   help=f"key poses per range of (23), endpoints included: N^7 poses (default {grid_default})")
    p.add_argument("--norm", default="2", choices=NORMS, help="induced norm (default 2)")
    p.add_argument("--wg", help="gain weight W_G = diag(a, b) (rows x, y), or 'frontal' (9,1) / 'sagittal' (1,9)")
    p.add_argument("--wa", help="actuator weight W_a = diag(w1..w6) (knee, hip x, hip y, hip y, hip x, knee), "
                   "or 'hips' for the paper's 6 diag(1, 1/9, 1/4, 1/4, 1/9, 1)")


def _weights(args, cfg):
    wg = wa = None
    if args.wg:
        presets = {"frontal": cfg.weights["wg_frontal"], "sagittal": cfg.weights["wg_sagittal"]}
        wg = presets[args.wg] if args.wg in presets else floats(args.wg, 2, "--wg")
        require(bool((wg > 0).all()), "--wg: weights must be > 0")
    if args.wa:
        wa = cfg.weights["wa_hips"] if args.wa == "hips" else floats(args.wa, 6, "--wa")
        require(bool((wa > 0).all()), "--wa: weights must be > 0")
    return wg, wa


def _grid(args) -> int:
    require(1 <= args.grid <= 12, f"--grid must be in 1..12, got {args.grid}")
    return args.grid


def _params(text: str, cfg):
    from bruce.analysis import biped5 as B

    return B.baseline_params() if text.strip() == "baseline" else B.parse_params(text, cfg)


def _cmd_biped5(args) -> int:
    from bruce.analysis import biped5 as B

    cfg = B.load_biped5()
    p = _params(args.params, cfg)
    wg, wa = _weights(args, cfg)
    n = _grid(args)
    res = B.grid_objectives(p, n, cfg, wg, wa)
    table = res.table(args.norm)
    if args.json:
        print_json({**table, "params": p.as_dict(), "grid": n, "norm": args.norm,
                    "wg": None if wg is None else wg, "wa": None if wa is None else wa,
                    "n_poses": res.n_poses, "n_singular_pinv": res.n_singular})
        return 0
    print(f"5-link biped, grid {n} ({res.n_poses} poses), {args.norm}-norm"
          + (f", W_G=diag{tuple(wg)}" if wg is not None else "") + (f", W_a=diag{tuple(wa)}" if wa is not None else ""))
    print("params: " + ", ".join(f"{k}={v:.4g}" for k, v in p.as_dict().items()))
    print(f"{'gain':6s}" + "".join(f"{r:>12s}" for r in ROWS))
    for g in GAINS:
        print(f"{g:6s}" + "".join(f"{table[f'{g}_{r}']:12.6g}" for r in ROWS))
    print(f"momentum gains: Hbar_aa pseudo-inverted at {res.n_singular} singular poses")
    return 0


def _cmd_optimize(args) -> int:
    from bruce.analysis import biped5 as B

    cfg = B.load_biped5()
    wg, wa = _weights(args, cfg)
    n = _grid(args)
    require(2 <= args.levels <= 5, "--levels must be in 2..5")
    require(0 <= args.maxiter <= 10000, "--maxiter must be in 0..10000")
    with engine_map(args) as map_fn:
        res = B.optimize(args.gain, args.rows, args.norm, n, wg, wa, cfg, optimize_inertia=args.inertia,
                         levels=args.levels, de_maxiter=args.maxiter, seed=args.seed,
                         progress=None if args.quiet else sys.stderr, map_fn=map_fn)
    if args.json:
        print_json({"params": res.params.as_dict(), "objective": res.objective, "gain": args.gain,
                    "rows": args.rows, "norm": args.norm, "grid": n, "evaluations": res.n_evaluations,
                    "seconds": res.seconds, "stages": res.stage_best})
        return 0
    print(f"optimal {args.gain}_{args.rows} ({args.norm}-norm, grid {n}): objective {res.objective:.6g}")
    print("params: " + ", ".join(f"{k}={v:.4f}" for k, v in res.params.as_dict().items()))
    print(f"{res.n_evaluations} evaluations in {res.seconds:.1f} s; best after stages: "
          + ", ".join(f"{k} {v:.6g}" for k, v in res.stage_best.items()))
    return 0


def _cmd_plot(args) -> int:
    from bruce.analysis import biped5 as B
    from bruce.analysis.plot import plot_gain_ellipses

    cfg = B.load_biped5()
    p = _params(args.params, cfg)
    require(1 <= args.poses <= 12, "--poses must be in 1..12")
    try:
        plot_gain_ellipses(p, args.out, args.poses, cfg)
    except (OSError, ValueError) as e:
        raise UserError(f"cannot write {args.out}: {e}") from None
    if args.json:
        print_json({"plot": os.path.abspath(args.out), "poses": args.poses, "params": args.params})
    else:
        print(args.out)
    return 0


def _cmd_bruce(args) -> int:
    import numpy as np

    from bruce.analysis.bruce_gains import BruceGains, configuration, named_poses
    from bruce.config import load_robot
    from bruce.enums import LEGS

    robot = load_robot()
    poses = named_poses(robot)
    if args.q:
        theta = floats(args.q, None, "--q")
        require(theta.size in (5, 10), f"--q: expected 5 or 10 joint angles, got {theta.size}")
        name = "custom"
    else:
        name = args.pose or "stand"
        require(name in poses, f"--pose: unknown pose {name!r} (known: {', '.join(poses)})")
        theta = poses[name]
    quat = floats(args.quat, 4, "--quat") if args.quat else None
    q = configuration(theta, quat)
    lower = np.tile(robot.joints.lower, 2)
    upper = np.tile(robot.joints.upper, 2)
    outside = [i for i in range(10) if not lower[i] - 1e-9 <= q[7 + i] <= upper[i] + 1e-9]
    legs = LEGS if args.stance == "both" else (args.stance[0],)     # "right" -> "r" (bruce.enums.LEGS)
    res = BruceGains(robot).compute(q, legs)
    if args.json:
        print_json({"pose": name, "q": q[7:], "quat_xyzw": q[3:7], "outside_joint_limits": outside,
                    "stance": {leg: res[leg].as_dict() for leg in legs}})
        return 0
    print(f"BRUCE pose {name}: q = " + ", ".join(f"{v:.3f}" for v in q[7:]))
    if outside:
        print(f"warning: joints {outside} outside the joint limits")
    for leg in legs:
        lg = res[leg]
        print(f"stance {leg} (contact mid_{leg}): c = ({lg.c[0]:.4f}, {lg.c[1]:.4f}, {lg.c[2]:.4f}) m"
              + ("  [Hbar_aa singular: pseudo-inverse]" if lg.singular else ""))
        print(f"  {'gain':5s}" + "".join(f"{r + ' ' + n:>10s}" for r in ROWS for n in ("2",)) +
              "".join(f"{'xy ' + n:>10s}" for n in ("1", "inf")))
        for i, g in enumerate(GAINS):
            vals = [lg.norms[i, r, 1] for r in range(3)] + [lg.norms[i, 0, 0], lg.norms[i, 0, 2]]
            print(f"  {g:5s}" + "".join(f"{v:10.4g}" for v in vals))
    return 0
