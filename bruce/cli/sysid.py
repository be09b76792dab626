"""``bruce sysid plan|run|fit|apply``: identification of the mass-inertial parameters (dissertation 2.4.3).

Heavy libraries (pinocchio, MuJoCo, cvxpy) are imported inside the command functions.
"""

from __future__ import annotations

import argparse
import sys

from bruce.cli.campaign import add_engine_args, engine_map
from bruce.cli.common import add_json_flag, output_file, positive_float, print_json
from bruce.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sysid", help="identify link masses/inertias: plan, run, fit, apply",
                       description="System identification of the mass-inertial parameters (dissertation 2.4.3): "
                       "an optimized Fourier excitation, executed with the robot hung by the torso, fitted by least "
                       "squares with a physically consistent log-det prior toward config/robot.toml. See "
                       "docs/sysid.md.")
    p.set_defaults(_parser=p)
    s = p.add_subparsers(dest="sysid_cmd", metavar="<command>", parser_class=type(p))

    c = s.add_parser("plan", help="optimize an excitation trajectory (and a held-out validation one)",
                     description="Finite Fourier series per joint minimizing the condition number of the "
                     "identifiable regressor within the limits of config/robot.toml and config/sysid.toml; also a "
                     "random feasible validation trajectory. Writes TOML.")
    c.add_argument("--out", type=output_file, required=True, help="plan file to write (TOML)")
    c.add_argument("--iters", type=int, default=40, help="L-BFGS-B iterations per start (default 40)")
    c.add_argument("--starts", type=int, default=2, help="random starts (default 2)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--periods", type=int, help="excitation periods to execute (default from config/sysid.toml)")
    c.add_argument("--base-frequency", type=positive_float, metavar="HZ",
                   help="fundamental of the series [Hz] (default from config/sysid.toml)")
    c.add_argument("--force", action="store_true", help="replace an existing --out")
    add_engine_args(c, "the random starts in parallel; default: in this process")
    add_json_flag(c)
    c.set_defaults(func=_plan)

    c = s.add_parser("run", help="execute a plan (simulation: robot hung by the torso) and record",
                     description="Joint PD tracking with nominal feed-forward; records q, dq, tau (.npz). "
                     "--perturb seed=N simulates a perturbed 'true' robot (masses +-20%%, COM 1 cm, inertias "
                     "x0.5-2).")
    c.add_argument("plan", nargs="?", help="plan file (not used with --stand)")
    c.add_argument("--stand", action="store_true", help="floating-base variant: standing on both feet, torso "
                   "swaying through leg IK (config/sysid.toml [standing]); no force sensing")
    g = c.add_mutually_exclusive_group(required=True)
    g.add_argument("--sim", action="store_true", help="MuJoCo, torso welded to the world")
    g.add_argument("--robot", action="store_true", help="the real robot (not available yet)")
    c.add_argument("--perturb", help="seed=N: simulate the perturbed robot of seed N (default: nominal)")
    c.add_argument("--noise", type=float, default=0.0, help="torque measurement noise std [N m] (default 0)")
    c.add_argument("--friction", action="store_true", help="simulate joint friction (viscous + dry) and perturbed "
                   "armature from the --perturb seed (hung runs)")
    c.add_argument("--noise-wrench", type=float, default=0.0,
                   help="hanger load-cell noise std [N, N m] (default 0)")
    c.add_argument("--record", required=True, help="record file to write (.npz)")
    c.add_argument("--force", action="store_true", help="replace an existing --record")
    add_json_flag(c)
    c.set_defaults(func=_run)

    c = s.add_parser("fit", help="identify parameters from a record",
                     description="Regularized least squares (eq. 2.192) with the log-det divergence toward the "
                     "nominal pseudo-inertias; reports per-body masses and the held-out torque RMS of the nominal "
                     "and identified models (rms_reduction = nominal / identified).")
    c.add_argument("record", nargs="+", help="one record, or several (e.g. hung + standing) fitted together")
    c.add_argument("--holdout", help="record whose validation segment is the held-out data (default: the same; "
                   "one record only)")
    c.add_argument("--reg-weight", type=positive_float, help="lambda [N^2 m^2] (default config/sysid.toml)")
    c.add_argument("--accel", choices=("diff", "sim"), help="accelerations: differentiate dq (default) or "
                   "MuJoCo's qacc")
    c.add_argument("--joint-params", action="store_true", help="also fit per-joint armature, viscous and Coulomb "
                   "friction (non-negative; hung records)")
    c.add_argument("--no-wrench", action="store_true", help="ignore the hanger load-cell wrench even if recorded "
                   "(joint torques only: the torso is then not fitted)")
    c.add_argument("--out", type=output_file, help="save the identified parameters for 'bruce sysid apply' (JSON)")
    c.add_argument("--force", action="store_true", help="replace an existing --out")
    add_json_flag(c)
    c.set_defaults(func=_fit)

    c = s.add_parser("apply", help="write the reviewed parameter file next to config/robot.toml",
                     description="Writes a complete robot config with the identified [links.*] sections "
                     "(default config/robot.identified.toml); prints the per-body changes; never overwrites "
                     "without --force and never touches robot.toml itself. Load it with "
                     "bruce.config.load_robot(path).")
    c.add_argument("fit", help="fit result from 'bruce sysid fit --out'")
    c.add_argument("--out", type=output_file, help="output path (default: robot.identified.toml next to robot.toml)")
    c.add_argument("--force", action="store_true", help="replace an existing output file")
    add_json_flag(c)
    c.set_defaults(func=_apply)


def _settings():
    from bruce.sysid.settings import load_sysid_settings

    return load_sysid_settings()


def _plan(args) -> int:
    import dataclasses

    from bruce.config import load_robot
    from bruce.sysid.excitation import (condition_number, feasibility_report,
                                        optimize_excitation, random_trajectory)
    from bruce.sysid.files import write_plan

    if args.iters < 0 or args.starts < 1:
        raise UserError("--iters must be >= 0 and --starts >= 1")
    robot = load_robot()
    cfg = _settings()
    s = cfg.excitation
    if args.base_frequency is not None:
        s = dataclasses.replace(s, f0=args.base_frequency)
    # the optimization takes tens of seconds (finite-difference L-BFGS-B per start): say so before it starts
    print(f"sysid plan: optimizing the excitation ({args.starts} starts x {args.iters} iterations, seed "
          f"{args.seed}); this takes a while...", file=sys.stderr, flush=True)
    with engine_map(args) as map_fn:
        exc, cond, feasible = optimize_excitation(robot, s, seed=args.seed, iterations=args.iters,
                                                  starts=args.starts, map_fn=map_fn)
    if not feasible:
        raise UserError("no feasible excitation found (try more --starts or another --seed)")
    val = random_trajectory(robot, s, seed=args.seed + 1000)
    periods = args.periods if args.periods is not None else int(cfg["run"].get("excitation_periods", 2))
    meta = {"condition_number": cond, "validation_condition_number": condition_number(robot, val),
            "excitation_periods": periods, "seed": args.seed}
    write_plan(args.out, {"excitation": exc, "validation": val}, meta, force=args.force)
    rep = {**meta, "out": args.out, "period_s": exc.period, "feasibility": feasibility_report(robot, exc, s)}
    if args.json:
        print_json(rep)
    else:
        f = rep["feasibility"]
        print(f"wrote {args.out}: condition number {cond:.4g} (validation {meta['validation_condition_number']:.4g}),"
              f" period {exc.period:.3g} s, max |dq| {f['max_velocity']:.3g} rad/s, max |tau| "
              f"{f['max_torque_nominal']:.3g} N m")
    return 0


def _parse_perturb(text: str | None) -> int | None:
    if text is None:
        return None
    t = text.strip()
    if t.startswith("seed="):
        t = t[5:]
    try:
        return int(t)
    except ValueError:
        raise UserError(f"--perturb: expected seed=N, got {text!r}") from None


def _run(args) -> int:
    import dataclasses

    import numpy as np

    from bruce.config import load_robot
    from bruce.sysid.files import read_plan, save_record
    from bruce.sysid.perturb import perturb_robot
    from bruce.sysid.run import simulate

    if args.robot:
        raise UserError("--robot: executing on the hardware is not implemented yet; use --sim")
    if not (np.isfinite(args.noise) and args.noise >= 0 and np.isfinite(args.noise_wrench)
            and args.noise_wrench >= 0):
        raise UserError("--noise and --noise-wrench must be >= 0")
    robot = load_robot()
    seed = _parse_perturb(args.perturb)
    truth = perturb_robot(robot, seed) if seed is not None else robot
    cfg = _settings()
    if args.stand:
        from bruce.sysid.standing import simulate_standing

        rec = simulate_standing(truth, robot, cfg.standing, noise_tau=args.noise,
                                noise_seed=0 if seed is None else seed)
        rec["plan"] = np.array("")
    else:
        if args.plan is None:
            raise UserError("a plan file is required (or --stand)")
        exc, val, meta = read_plan(args.plan)
        s = cfg.run
        if "excitation_periods" in meta:
            s = dataclasses.replace(s, excitation_periods=int(meta["excitation_periods"]))
        from bruce.sysid.perturb import perturb_joints

        tj = perturb_joints(robot, 0 if seed is None else seed) if args.friction else None
        rec = simulate(truth, robot, exc, val, s, noise_tau=args.noise,
                       noise_seed=0 if seed is None else seed, noise_wrench=args.noise_wrench, true_joints=tj)
        rec["plan"] = np.array(open(args.plan).read())
    rec["perturb_seed"] = np.array(-1 if seed is None else seed)
    save_record(args.record, rec, force=args.force)
    err = rec["q"] - rec["q_des"]
    rep = {"record": args.record, "samples": int(len(rec["t"])), "duration_s": float(rec["t"][-1]),
           "perturb_seed": int(rec["perturb_seed"]), "tracking_err_max_rad": float(np.abs(err).max()),
           "tau_max": float(np.abs(rec["tau_cmd"]).max())}
    if args.json:
        print_json(rep)
    else:
        print(f"wrote {args.record}: {rep['samples']} samples, {rep['duration_s']:.1f} s, perturb seed "
              f"{rep['perturb_seed']}, tracking error max {rep['tracking_err_max_rad']:.2e} rad")
    return 0


def _fit(args) -> int:
    import dataclasses

    from bruce.config import load_robot
    from bruce.sysid.files import load_record, save_fit
    from bruce.sysid.fit import fit_record, fit_records

    recs = [load_record(f) for f in args.record]
    if args.holdout and len(recs) > 1:
        raise UserError("--holdout works with one record only")
    hold = load_record(args.holdout) if args.holdout else None
    over = {"reg_weight": args.reg_weight, "accel": args.accel, "use_wrench": False if args.no_wrench else None,
            "joint_params": True if args.joint_params else None}
    s = dataclasses.replace(_settings().fit, **{k: v for k, v in over.items() if v is not None})
    robot = load_robot()
    res = fit_record(robot, recs[0], s, hold) if len(recs) == 1 else fit_records(robot, recs, s)
    rep = res.report
    if args.out:
        save_fit(args.out, res.params, res.bodies, rep, force=args.force)
    if args.json:
        print_json(rep)
        return 0
    truth = "mass_true" in rep["bodies"][0]
    print(f"{'body':<12} {'m_nominal':>9} {'m_ident':>9}" + (f" {'m_true':>9} {'err':>7}" if truth else "")
          + "  min eig J")
    for b in rep["bodies"]:
        line = f"{b['body']:<12} {b['mass_nominal']:9.5f} {b['mass']:9.5f}"
        if truth:
            line += f" {b['mass_true']:9.5f} {100 * b['mass_rel_err']:6.2f}%"
        print(line + f"  {b['pseudo_inertia_min_eig']:.3g}")
    print(f"held-out torque RMS: nominal {rep['rms_nominal']:.4g} N m, identified {rep['rms_identified']:.4g} N m "
          f"(reduction {rep['rms_reduction']:.3g}x)" +
          (f", true model {rep['rms_true']:.4g} N m" if "rms_true" in rep else ""))
    print(f"physically consistent: {rep['physically_consistent']}; solver {rep['solver']} ({rep['status']})")
    print("note: per-link masses are not identifiable from joint torques (only combinations are; docs/sysid.md)")
    if args.out:
        print(f"wrote {args.out}")
    return 0


def _apply(args) -> int:
    from pathlib import Path

    from bruce.config import config_dir, load_robot
    from bruce.sysid.files import load_fit, write_identified
    from bruce.sysid.params import BODY_NAMES, N_PARAMS, is_consistent, params_to_link

    params, bodies, rep = load_fit(args.fit)
    bad = [b for b in bodies if not is_consistent(params[BODY_NAMES.index(b) * N_PARAMS:][:N_PARAMS])]
    if bad:
        raise UserError(f"{args.fit}: physically inconsistent bodies {bad}; refusing to write")
    robot_toml = config_dir() / "robot.toml"
    out = Path(args.out) if args.out else robot_toml.with_name("robot.identified.toml")
    robot = load_robot()
    header = (f"IDENTIFIED mass properties written by 'bruce sysid apply {args.fit}' from the nominal {robot_toml.name}.\n"
              f"Review before use: held-out torque RMS nominal {rep.get('rms_nominal', float('nan')):.4g} N m -> "
              f"identified {rep.get('rms_identified', float('nan')):.4g} N m.\n"
              "Per-link masses are not all identifiable from joint torques (docs/sysid.md); the dynamics are.\n"
              f"Load with bruce.config.load_robot('{out.name}').")
    new = write_identified(out, robot, robot_toml, params, bodies, header, force=args.force)
    changes = []
    for b in bodies:
        old = robot.links[b].mass if b != "body" else robot.body.mass
        li = params_to_link(params[BODY_NAMES.index(b) * N_PARAMS:][:N_PARAMS])
        changes.append({"body": b, "mass_nominal": old, "mass": li.mass})
    if args.json:
        print_json({"out": str(out), "mass_total": new.mass_total, "changes": changes})
    else:
        for c in changes:
            print(f"{c['body']:<12} mass {c['mass_nominal']:.5f} -> {c['mass']:.5f} kg")
        print(f"wrote {out} (total mass {new.mass_total:.4f} kg); robot.toml unchanged", file=sys.stdout)
    return 0
