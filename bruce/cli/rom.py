"""``bruce rom``: reduced-order (LIP + ballistic) push-recovery experiments of dissertation section 3.5.

``push`` simulates one push; ``region`` finds the largest survived force per direction by bisection and the
theoretical boundary (3.109-3.110 + viability kernel); ``fig45`` runs the same pushes on the full robot (MuJoCo,
the inline runner) with N = 1, 2, 3 preview steps (dissertation fig. 4.5); ``fig28``, ``fig33``, ``fig34``, ``fig35``,
``fig37`` plot the figures 2.8, 3.3, 3.4, 3.5 and 3.7 (at 370 N) from the planner's and the gait's own code. Defaults: gait set ``rom`` (Table 3.2)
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

import numpy as np

from bruce import GRAVITY
from bruce.cli.campaign import add_engine_args, engine_map
from bruce.cli.common import (add_json_flag, finite_float, float_list, output_file, positive_float, positive_int,
                              print_json, require)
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
    _register_figures(s)


def _figure_parser(s: argparse._SubParsersAction, name: str, help: str, description: str) -> argparse.ArgumentParser:
    q = s.add_parser(name, help=help, description=description)
    q.add_argument("--out", type=output_file, required=True, metavar="FILE", help="the figure (PNG/PDF/SVG)")
    add_json_flag(q)
    return q


def _register_figures(s: argparse._SubParsersAction) -> None:
    """The figures of chapters 2 and 3 (``bruce.analysis.dissertation_figs``): one subcommand per figure."""
    q = _figure_parser(s, "fig28", "the open-loop LIP walking pattern (figure 2.8)",
                       "The open-loop walking pattern of dissertation 2.3.3 (eqs 2.152-2.165, the pattern generator of "
                       "bruce sim --scenario openloop): equal steps of (vx T, 0, yaw_rate T), T = T_s + T_d, from rest "
                       "to rest. Defaults: the figure's stated values (0.1 m/s, 0.1 rad/s, CoM height 0.3 m, d = "
                       "0.1 m, T_s 0.3 s, T_d 0.1 s); the number of steps (not stated) from config/demos.toml "
                       "[openloop] n_steps.")
    q.add_argument("--vx", type=finite_float, default=0.1, help="average forward velocity [m/s] (default 0.1)")
    q.add_argument("--yaw-rate", type=finite_float, default=0.1, help="yaw rate [rad/s] (default 0.1)")
    q.add_argument("--com-height", type=positive_float, default=0.3, help="CoM height [m] (default 0.3)")
    q.add_argument("--width", type=_nonneg, default=0.1, help="lateral foot distance d [m] (default 0.1)")
    q.add_argument("--ts", type=positive_float, default=0.3, help="single-stance duration T_s [s] (default 0.3)")
    q.add_argument("--td", type=positive_float, default=0.1, help="double-stance duration T_d [s] (default 0.1)")
    q.add_argument("--steps", type=positive_int, default=None, help="body changes N (default config/demos.toml "
                   "[openloop] n_steps; at most 200)")
    q.set_defaults(func=cmd_fig28)
    q = _figure_parser(s, "fig33", "the nominal initial DCM offset b_x against v_x, T_s and T_f (figure 3.3)",
                       "b_x of the nominal gait (eq. 3.58, bruce.control.dcm.nominal): (a) against T_s without flight, "
                       "(b) over (T_s, T_f), one curve/surface per v_x. omega from the gait set's CoM height (default "
                       "set rom, Table 3.2: c_z 0.8 m, omega 3.50 1/s); T_s and T_f span the set's [T_s_min, "
                       "T_s_max] and [T_f_min, T_f_max].")
    add_gait_args(q, "rom")
    q.add_argument("--vx", type=float_list(name="--vx"), default=np.array([0.25, 0.75]), metavar="V,V,...",
                   help="average forward velocities [m/s] (default 0.25,0.75: the figure's bottom and top layers)")
    q.set_defaults(func=cmd_fig33)
    q = _figure_parser(s, "fig34", "nominal walking patterns for several stance durations (figure 3.4)",
                       "The nominal periodic gait (eqs 3.51-3.73) propagated by the LIP, without flight, one row per "
                       "stance duration: CoM, DCM and footholds in the plane. Defaults: the figure's 0.1 m/s, CoM "
                       "height 0.3 m and step width 0.1 m; the T_s values (not stated in the figure) 0.2,0.3,0.4,0.5.")
    q.add_argument("--ts", type=float_list(name="--ts"), default=np.array([0.2, 0.3, 0.4, 0.5]), metavar="T,T,...",
                   help="stance durations [s] (default 0.2,0.3,0.4,0.5; 1-8 values in (0, 2])")
    q.add_argument("--vx", type=finite_float, default=0.1, help="average forward velocity [m/s] (default 0.1)")
    q.add_argument("--com-height", type=positive_float, default=0.3, help="CoM height [m] (default 0.3)")
    q.add_argument("--width", type=_nonneg, default=0.1, help="step width d_y [m] (default 0.1)")
    q.add_argument("--duration", type=positive_float, default=3.0, help="walked time [s] (default 3, at most 60)")
    q.set_defaults(func=cmd_fig34)
    q = _figure_parser(s, "fig35", "the gait viability condition: next-footstep region and DCM kernel (figure 3.5)",
                       "For a nominal left-stance cycle of the gait set (default rom, Table 3.2) at the velocity of "
                       "[rom.experiment]: the next (right) footstep region p_0 + [L_min, L_max] (green), the DCM "
                       "viability kernel (gray; bruce.control.dcm.viability, eta at T_s_min, or T_s with "
                       "--fixed-timing), the nominal DCM path and xi_T at the next touchdown.")
    add_gait_args(q, "rom")
    q.add_argument("--vx", type=finite_float, default=None, help="forward velocity [m/s] (default [rom.experiment])")
    q.add_argument("--vy", type=finite_float, default=None, help="lateral velocity [m/s] (default [rom.experiment])")
    q.add_argument("--fixed-timing", action="store_true", help="the kernel of fixed timing (eta at the nominal T_s)")
    q.set_defaults(func=cmd_fig35)
    q = _figure_parser(s, "fig37", "the reduced-order push with N = 1, 2, 3 preview steps (figure 3.7)",
                       "bruce rom push once per N with optimized timing, one row each like the dissertation's figure "
                       "3.7 (plane, lateral positions, lateral velocity, solved T_s* and T_f*), and once with fixed "
                       "timing (reported, not plotted: the dissertation says it falls). Defaults: 370 N (the issue's "
                       "value; the dissertation's copy withholds it) at 90 deg, gait set rom and [rom.experiment].")
    add_gait_args(q, "rom")
    q.add_argument("--force", type=_nonneg, default=370.0, help="push magnitude [N] (default 370)")
    q.add_argument("--angle", type=finite_float, default=90.0, help="push direction [deg] (default 90 = +y)")
    q.add_argument("--previews", default="1,2,3", metavar="N,N,...", help="preview steps, one row each (default 1,2,3)")
    q.set_defaults(func=cmd_fig37, vx=None, vy=None, push_time=None, push_duration=None, dt=None, duration=None,
                   preview=None)


def _done(args: argparse.Namespace, out: dict[str, Any], text: str) -> int:
    from bruce.analysis.dissertation_figs import round_floats

    out["plot"] = args.out
    if args.json:
        print_json(round_floats(out))
    else:
        print(f"{text}\n  plot: {args.out}")
    return 0


def cmd_fig28(args: argparse.Namespace) -> int:
    from bruce.analysis.dissertation_figs import openloop_summary, openloop_walk, plot_openloop
    from bruce.control.openloop import load_openloop_params

    n = args.steps if args.steps is not None else load_openloop_params().n_steps
    require(n <= 200, f"--steps must be at most 200, got {n}")
    omega = math.sqrt(GRAVITY / args.com_height)
    pat, t, x = openloop_walk(args.vx, args.yaw_rate, omega, args.width, args.ts, args.td, n)
    out = openloop_summary(pat, t, x)
    out.update({"vx": args.vx, "yaw_rate": args.yaw_rate, "com_height": args.com_height, "width": args.width,
                "T_s": args.ts, "T_d": args.td})
    plot_openloop(pat, t, x, args.out, f"fig. 2.8: open-loop LIP walking, {args.vx:g} m/s, {args.yaw_rate:g} rad/s, "
                  f"c_z {args.com_height:g} m, d {args.width:g} m, T_s {args.ts:g} s, T_d {args.td:g} s")
    fb = out["final_body"]
    return _done(args, out, f"{out['steps']} steps in {out['duration_s']:.2f} s: body ends at ({fb[0]:.3f}, "
                 f"{fb[1]:.3f}) m, yaw {math.degrees(fb[2]):.1f} deg; max CoM speed {out['max_com_speed']:.3f} m/s")


def cmd_fig33(args: argparse.Namespace) -> int:
    from bruce.analysis.dissertation_figs import bx_grid, plot_bx

    g = gait_from_args(args)
    vxs = [float(v) for v in args.vx]
    require(1 <= len(vxs) <= 6, f"--vx: 1 to 6 velocities, got {len(vxs)}")
    ts = np.linspace(g.T_s_min, g.T_s_max, 31)
    tf = np.linspace(g.T_f_min, max(g.T_f_max, g.T_f_min + 0.1), 21)
    plot_bx(g.omega, ts, tf, vxs, args.out, f"fig. 3.3: nominal initial DCM offset b_x, gait set {g.name}, "
            f"omega {g.omega:.2f} 1/s (c_z {g.com_height:g} m)")
    per: dict[str, Any] = {}
    for vx in vxs:
        grid = bx_grid(g.omega, ts, tf, vx)
        per[f"{vx:g}"] = {"b_x_T_f0_at_T_s_min": grid[0, 0], "b_x_T_f0_at_T_s_max": grid[0, -1],
                          "b_x_T_f_max_at_T_s_min": grid[-1, 0], "b_x_T_f_max_at_T_s_max": grid[-1, -1],
                          "T_f_effect_max_rel": float(np.max(np.abs(grid / grid[0] - 1.0))) if vx else 0.0}
    out = {"gait": g.name, "omega": g.omega, "T_s_range": [ts[0], ts[-1]], "T_f_range": [tf[0], tf[-1]], "vx": per}
    lines = [f"v_x {k} m/s: b_x {v['b_x_T_f0_at_T_s_min']:.4f} m at T_s {ts[0]:g} s -> "
             f"{v['b_x_T_f0_at_T_s_max']:.4f} m at {ts[-1]:g} s (T_f = 0); T_f changes it by at most "
             f"{100 * v['T_f_effect_max_rel']:.1f} %" for k, v in per.items()]
    return _done(args, out, "\n".join(lines))


def cmd_fig34(args: argparse.Namespace) -> int:
    from bruce.analysis.dissertation_figs import lateral_sway, nominal_walk, plot_nominal_walks

    tss = [float(v) for v in args.ts]
    require(1 <= len(tss) <= 8 and all(0 < v <= 2 for v in tss), f"--ts: 1 to 8 values in (0, 2], got {tss}")
    require(args.duration <= 60, f"--duration must be at most 60 s, got {args.duration:g}")
    omega = math.sqrt(GRAVITY / args.com_height)
    walks = {ts: nominal_walk(omega, ts, 0.0, args.vx, 0.0, args.width, args.duration) for ts in tss}
    plot_nominal_walks(walks, args.out, f"fig. 3.4: nominal gait, {args.vx:g} m/s, c_z {args.com_height:g} m, step "
                       f"width {args.width:g} m, T_f = 0")
    sway = {f"{ts:g}": lateral_sway(w) for ts, w in walks.items()}
    out = {"vx": args.vx, "com_height": args.com_height, "width": args.width, "omega": omega,
           "duration_s": args.duration, "lateral_sway_m": sway,
           "step_length_m": {f"{ts:g}": args.vx * ts for ts in tss}}
    return _done(args, out, "lateral CoM sway: " + ", ".join(f"T_s {k} s: {100 * v:.1f} cm" for k, v in sway.items()))


def cmd_fig35(args: argparse.Namespace) -> int:
    from bruce.analysis.dissertation_figs import plot_viability, viability_picture

    g, exp = _setup(argparse.Namespace(**{**vars(args), "push_time": None, "push_duration": None, "dt": None,
                                          "duration": None, "preview": None}))
    pic = viability_picture(g, exp.velocity, args.fixed_timing)
    timing = "fixed timing (T_s)" if args.fixed_timing else "optimized timing (T_s_min)"
    plot_viability(pic, args.out, f"fig. 3.5: gait viability, set {g.name}, v = ({exp.velocity[0]:g}, "
                   f"{exp.velocity[1]:g}) m/s, {timing}: {'viable' if pic['viable'] else 'not viable'}")
    out = {"gait": g.name, "velocity": list(exp.velocity), "fixed_timing": args.fixed_timing,
           "p0": pic["p0"], "p1": pic["p1"], "footstep_region": {"lo": pic["region"][0], "hi": pic["region"][1]},
           "viability_kernel": {"lo": pic["kernel"][0], "hi": pic["kernel"][1]}, "T_s_kernel": pic["T_s_kernel"],
           "xi_T": pic["xi_T"], "viable": pic["viable"]}
    klo, khi = pic["kernel"]
    return _done(args, out, f"kernel x [{klo[0]:.3f}, {khi[0]:.3f}] m, y [{klo[1]:.3f}, {khi[1]:.3f}] m; xi_T "
                 f"({pic['xi_T'][0]:.3f}, {pic['xi_T'][1]:.3f}) m: {'viable' if pic['viable'] else 'NOT viable'}")


def cmd_fig37(args: argparse.Namespace) -> int:
    from bruce.analysis.rom_plot import plot_push_rows
    from bruce.control.rom.experiments import run_push, summarize

    ns = _previews(args.previews)
    g, exp = _setup(args)
    rows, per = {}, {}
    for n in ns:
        res = run_push(g, exp, args.force, args.angle, n, False, exp.duration)
        rows[f"N = {n}"] = res
        per[str(n)] = {**summarize(res, exp), "com_y_end_m": float(res.c[-1, 1])}   # how far the push moved it
    fixed = summarize(run_push(g, exp, args.force, args.angle, None, True, exp.duration), exp)
    plot_push_rows(rows, args.out, f"fig. 3.7: push {args.force:g} N at {args.angle:g} deg, {exp.push_duration:g} s "
                   f"at {exp.push_time:g} s, gait set {g.name}, optimized timing; rows N = "
                   f"{', '.join(map(str, ns))}", (exp.push_time, exp.push_duration))
    out = {"gait": g.name, "force": args.force, "angle_deg": args.angle, "previews": per,
           "fixed_timing": {"preview": g.preview, **fixed}}
    lines = [f"N = {n}: {'survived' if o['survived'] else 'FELL at %.2f s' % o['t_fell']}, recovery "
             f"{_opt(o['recovery_time'], '.2f', 's', 'not within the run')}, max DCM offset "
             f"{o['max_dcm_offset']:.3f} m, shortest flight after the push {_opt(o['min_T_f_after_push'], '.3f', 's')}"
             f", CoM ends at y = {o['com_y_end_m']:.3f} m" for n, o in per.items()]
    lines.append(f"fixed timing (N = {g.preview}): "
                 f"{'survived' if fixed['survived'] else 'FELL at %.2f s' % fixed['t_fell']}")
    return _done(args, out, "\n".join(lines))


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
