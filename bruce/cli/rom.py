"""``bruce rom``: reduced-order (LIP + ballistic) push-recovery experiments of dissertation section 3.5.

``push`` simulates one push; ``region`` finds the largest survived force per direction by bisection and the
theoretical boundary (3.109-3.110 + viability kernel); ``fig45`` runs the same pushes on the full robot (MuJoCo,
the inline runner) with N = 1, 2, 3 preview steps (dissertation fig. 4.5). Defaults: gait set ``rom`` (Table 3.2)
and its ``[rom.experiment]`` table in ``config/gait.toml``; every value can be overridden (``--set KEY=VALUE``,
options below).
"Fell" = the DCM offset from the stance foot exceeded fall_factor x (max step + max capture bound) on an axis (see
``bruce.control.rom.sim``). Angles: 0 deg = +x (forward), 90 deg = +y (left).
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
import sys
from typing import Any

from bruce.cli.campaign import add_engine_args, engine_map
from bruce.cli.common import add_json_flag, finite_float, output_file, positive_float, positive_int, print_json
from bruce.cli.plan import add_gait_args, gait_from_args
from bruce.errors import UserError


def _nonneg(text: str) -> float:
    v = finite_float(text)
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0: {text!r}")
    return v


def _common(p: argparse.ArgumentParser) -> None:
    add_gait_args(p, "rom")
    p.add_argument("--preview", type=positive_int, default=None, help="preview steps N (default from the gait set)")
    p.add_argument("--fixed-timing", action="store_true", help="do not optimize the stance/flight durations")
    p.add_argument("--vx", type=finite_float, default=None, help="nominal forward velocity [m/s]")
    p.add_argument("--vy", type=finite_float, default=None, help="nominal lateral velocity [m/s]")
    p.add_argument("--push-time", type=_nonneg, default=None, help="push start [s]")
    p.add_argument("--push-duration", type=_nonneg, default=None, help="push duration [s]")
    p.add_argument("--dt", type=positive_float, default=None, help="re-planning period [s] (default 0.002)")
    p.add_argument("--duration", type=positive_float, default=None, help="simulated time [s]")
    add_json_flag(p)
    p.add_argument("--plot", type=output_file, default=None, metavar="FILE",
                   help="write a figure (PNG/PDF/SVG by extension)")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rom", help="reduced-order push-recovery experiments and force regions (--json, plots)",
                       description=__doc__)
    p.set_defaults(_parser=p)
    s = p.add_subparsers(dest="rom_cmd", metavar="<subcommand>", parser_class=type(p))
    q = s.add_parser("push", help="simulate one push (figure 3.7)", description="Simulate one constant push on the "
                     "CoM of the reduced-order walker with the footstep planner in the loop.")
    q.add_argument("--force", type=_nonneg, required=True, help="push magnitude [N] (>= 0)")
    q.add_argument("--angle", type=finite_float, default=90.0, help="push direction [deg] (0 = +x, 90 = +y)")
    _common(q)
    q.set_defaults(func=cmd_push)
    r = s.add_parser("region", help="largest survived force per direction vs theory (figure 3.6)",
                     description="For K push directions, the largest survived force (bisection) and the theoretical "
                     "boundary from (3.109)-(3.110) and the viability kernel.")
    r.add_argument("--angles", type=positive_int, default=16, help="number of evenly spaced directions (default 16)")
    r.add_argument("--tol", type=positive_float, default=1.0, help="bisection tolerance [N] (default 1)")
    add_engine_args(r, "the directions in parallel; default: in this process")
    _common(r)
    r.set_defaults(func=cmd_region)
    f = s.add_parser("fig45", help="the same pushes on the full robot with N = 1, 2, 3 preview steps (figure 4.5)",
                     description="Run a bruce sim scenario (inline runner, the full robot in MuJoCo) once per number "
                     "of preview steps N and plot them like the dissertation's figure 4.5 (rows N; columns: path, "
                     "lateral positions, lateral velocity, planned step duration). Per push: survived, and how far "
                     "the CoM was thrown off the path it walked before the push (max within 2 s) [m].")
    f.add_argument("--scenario", default="push", help="bruce sim scenario (default push: four 12 N pushes while "
                   "walking at 0.3 m/s)")
    f.add_argument("--push", action="append", default=[], metavar="T:F:ANGLE[:DUR[:BODY]]",
                   help="as bruce sim --push (repeatable; replaces the scenario's)")
    f.add_argument("--duration", type=positive_float, default=None, help="simulated seconds (default the scenario's, "
                   "or longer: until 2.1 s after the last push ends)")
    f.add_argument("--previews", default="1,2,3", metavar="N,N,...", help="preview steps to compare (default 1,2,3)")
    f.add_argument("--out", type=output_file, required=True, metavar="FILE", help="the figure (PNG/PDF/SVG)")
    add_json_flag(f)
    f.set_defaults(func=cmd_fig45)


def _setup(args: argparse.Namespace) -> tuple[Any, Any]:
    from bruce.control.dcm.params import experiment_table
    from bruce.control.rom.experiments import Experiment

    g = gait_from_args(args)
    try:
        table = experiment_table(args.gait, args.gait_file)
    except UserError:
        table = {}
    exp = Experiment.from_table(table)
    ov: dict[str, Any] = {}
    if args.vx is not None or args.vy is not None:
        ov["velocity"] = (args.vx if args.vx is not None else exp.velocity[0],
                          args.vy if args.vy is not None else exp.velocity[1])
    for k in ("push_time", "push_duration", "dt", "duration"):
        if getattr(args, k) is not None:
            ov[k] = getattr(args, k)
    exp = Experiment(**{**exp.__dict__, **ov})
    exp.validate()
    if args.preview is not None and args.preview < 1:
        raise UserError(f"--preview must be >= 1, got {args.preview}")
    return g, exp


def cmd_push(args: argparse.Namespace) -> int:
    from bruce.control.rom.experiments import run_push, summarize

    g, exp = _setup(args)
    res = run_push(g, exp, args.force, args.angle, args.preview, args.fixed_timing, exp.duration)
    out = summarize(res, exp)
    out.update({"force": args.force, "angle_deg": args.angle, "preview": args.preview or g.preview,
                "fixed_timing": args.fixed_timing, "gait": g.name})
    if args.plot:
        from bruce.analysis.rom_plot import plot_push

        mode = "fixed timing" if args.fixed_timing else "optimized timing"
        plot_push(res, args.plot, f"push {args.force:g} N at {args.angle:g} deg, N = {out['preview']}, {mode}: "
                  f"{'survived' if out['survived'] else 'fell'}", (exp.push_time, exp.push_duration))
        out["plot"] = args.plot
    if args.json:
        print_json(out)
    else:
        print(push_summary(out))
    return 0


def _opt(v: float | None, fmt: str, unit: str, none: str = "-") -> str:
    return none if v is None else f"{v:{fmt}} {unit}"


def push_summary(o: dict[str, Any]) -> str:
    """The result of ``bruce rom push`` for a person (the style of ``bruce sim``'s summary; ``--json`` has it all)."""
    timing = "fixed timing" if o["fixed_timing"] else "optimized timing"
    verdict = "survived" if o["survived"] else f"FELL at t = {o['t_fell']:.2f} s"
    fx, fy = o["fall_threshold"]
    lines = [f"push {o['force']:g} N at {o['angle_deg']:g} deg on gait {o['gait']} (preview N = {o['preview']}, "
             f"{timing}): {verdict}",
             f"  steps after the push {o['steps']}, max DCM offset {o['max_dcm_offset']:.3f} m "
             f"(fall threshold x {fx:.3f} m, y {fy:.3f} m), recovery "
             + _opt(o["recovery_time"], ".2f", "s", "not within the run"),
             f"  shortest stance {_opt(o['min_T_s'], '.3f', 's')}, shortest flight after the push "
             f"{_opt(o['min_T_f_after_push'], '.3f', 's')}; QP solves {o['qp_solves']}, failures {o['qp_failures']}"]
    if "plot" in o:
        lines.append(f"  plot: {o['plot']}")
    return "\n".join(lines)


def cmd_region(args: argparse.Namespace) -> int:
    from bruce.control.rom.experiments import force_region

    g, exp = _setup(args)
    tty = sys.stderr.isatty()

    def progress(i: int, n: int) -> None:
        bar = "#" * int(30 * i / n)
        lead, end = ("\r", "") if tty else ("", "\n")
        sys.stderr.write(f"{lead}rom region [{bar:<30}] {i}/{n} directions{end}")
        if tty and i == n:
            sys.stderr.write("\n")
        sys.stderr.flush()

    with engine_map(args) as map_fn:
        out = force_region(g, exp, args.angles, args.preview, args.fixed_timing, args.tol, progress, map_fn=map_fn)
    diffs = [abs(s - t) for s, t in zip(out["max_force_sim"], out["max_force_theory"])
             if math.isfinite(s) and math.isfinite(t)]
    rel = [abs(s - t) / t for s, t in zip(out["max_force_sim"], out["max_force_theory"])
           if math.isfinite(s) and math.isfinite(t) and t > 0]
    out.update({"max_abs_disagreement": max(diffs) if diffs else None,
                "max_rel_disagreement": max(rel) if rel else None,
                "preview": args.preview or g.preview, "fixed_timing": args.fixed_timing, "tol": args.tol,
                "gait": g.name})
    if args.plot:
        from bruce.analysis.rom_plot import plot_region

        label = f"N={out['preview']}, {'fixed' if args.fixed_timing else 'optimized'} timing"
        plot_region(out["angles_deg"], {label: (out["max_force_sim"], out["max_force_theory"])}, args.plot)
        out["plot"] = args.plot
    if args.json:
        print_json(out)
    else:
        for a, s, t in zip(out["angles_deg"], out["max_force_sim"], out["max_force_theory"]):
            print(f"{a:7.1f} deg: sim {s:9.1f} N   theory {t:9.1f} N")
        print(f"largest disagreement: {out['max_abs_disagreement']} N ({out['max_rel_disagreement']})")
    return 0


def _previews(text: str) -> list[int]:
    try:
        ns = sorted({int(x) for x in text.split(",") if x.strip()})
    except ValueError:
        raise UserError(f"--previews: expected integers like 1,2,3, got {text!r}") from None
    if not ns or ns[0] < 1 or ns[-1] > 10:
        raise UserError(f"--previews: each N must be 1..10, got {text!r}")
    return ns


def cmd_fig45(args: argparse.Namespace) -> int:
    ns = _previews(args.previews)           # before the heavy imports: a typo is one line at once
    from bruce.analysis.fig45_plot import AFTER_S, plot_fig45, push_deviation
    from bruce.campaign.run import preview_hook
    from bruce.config import load_robot
    from bruce.threads.simrun import build_scenario, run_inline_scenario

    scen = build_scenario(argparse.Namespace(scenario=args.scenario, duration=args.duration, vx=None, vy=None,
                                             yaw_rate=None, push=args.push, terrain=None, gait=None,
                                             sensor_fault=[]))
    if not scen.pushes:
        raise UserError(f"scenario {scen.name!r} has no push: give --push T:F:ANGLE")
    if args.duration is None:       # long enough to measure the last push (the push scenario ends 2 s after its last)
        end = max(p.t + p.duration for p in scen.pushes) + AFTER_S + 0.1
        scen = replace(scen, duration=max(scen.duration, round(end, 3)))
    robot = load_robot()
    runs, out = {}, {"scenario": scen.name, "duration_s": scen.duration, "previews": {}}
    for n in ns:
        sys.stderr.write(f"rom fig45: N = {n} ({scen.duration:g} s simulated)\n")
        sys.stderr.flush()
        drv, summ = run_inline_scenario(robot, scen, wrap=preview_hook(n))
        log = drv.log.arrays()
        runs[n] = (log, summ)
        pushes = []
        for p in summ["pushes"]:
            dev = push_deviation(log, p["t"], p["duration"])
            pushes.append({"t": p["t"], "force": p["force"], "angle": p["angle"], "body": p["body"],
                           "survived": p["survived"], "off_path_max_m": dev["max"], "off_path_end_m": dev["end"]})
        out["previews"][str(n)] = {"fell": summ["fell"], "t_fell": summ["t_fell"], "pushes": pushes,
                                   "survived": sum(p["survived"] for p in pushes),
                                   "max_tilt_deg": summ["max_tilt_deg"], "steps": summ["steps"],
                                   "mean_velocity": summ["mean_velocity"]}
    plot_fig45(runs, args.out, f"fig. 4.5 on the simulated BRUCE: scenario {scen.name}, "
               f"N = {', '.join(map(str, ns))} preview steps")
    out["plot"] = args.out
    if args.json:
        print_json(out)
    else:
        for n in ns:
            o = out["previews"][str(n)]
            devs = ", ".join("-" if p["off_path_max_m"] is None else
                             f"{100 * p['off_path_max_m']:.1f}/{100 * p['off_path_end_m']:.1f}" for p in o["pushes"])
            print(f"N = {n}: {'FELL at %.2f s' % o['t_fell'] if o['fell'] else 'stayed up'}, pushes survived "
                  f"{o['survived']}/{len(o['pushes'])}, CoM off its path per push (max/2 s after) {devs} cm, max tilt "
                  f"{o['max_tilt_deg']:.1f} deg")
        print(f"  plot: {args.out}")
    return 0
