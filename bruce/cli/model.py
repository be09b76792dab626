"""``bruce model params|fk|ik|actuator|check|stand``: the robot model from the command line (JSON for tools).

Heavy imports (numba kernels, pinocchio, MuJoCo) happen inside the command functions.
"""

from __future__ import annotations

import argparse

from bruce.cli.common import add_json_flag, float_list, print_json

LEG_CHOICES = ("right", "left")
POINT_CHOICES = ("mid", "toe", "heel", "ankle")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("model", help="robot model: parameters, FK, IK, actuator maps, cross-checks",
                       description="The BRUCE robot model built from config/robot.toml. Angles are DH joint angles "
                       "(dissertation eq. 2.7), positions in metres in the base frame (x forward, y left, z up).")
    p.set_defaults(_parser=p)
    cmds = p.add_subparsers(dest="model_command", metavar="<subcommand>", parser_class=type(p))

    c = cmds.add_parser("params", help="kinematic constants and total mass",
                        description="Leg geometry constants of eqs. 2.8-2.25 [m] (hy positive) and the total mass [kg].")
    add_json_flag(c)
    c.set_defaults(func=_params)

    c = cmds.add_parser("fk", help="leg forward kinematics",
                        description="Toe, mid-foot, heel and ankle positions [m] and the foot orientation R = bR_f "
                        "(eq. 2.26) in the base frame, from five DH angles.")
    c.add_argument("--leg", choices=LEG_CHOICES, required=True)
    c.add_argument("--theta", type=float_list(5, "--theta"), required=True, metavar="t1,t2,t3,t4,t5",
                   help="DH joint angles [rad]: hip yaw, hip roll, hip pitch, knee, ankle")
    add_json_flag(c)
    c.set_defaults(func=_fk)

    c = cmds.add_parser("ik", help="leg inverse kinematics",
                        description="Five DH angles that put a foot point at --p with the foot x axis (toe "
                        "direction) along --x-dir, both in the base frame (eqs. 2.87-2.113). Exit 2 with one line "
                        "if the target is unreachable, the direction invalid or the solution outside joint limits.")
    c.add_argument("--leg", choices=LEG_CHOICES, required=True)
    c.add_argument("--p", type=float_list(3, "--p"), required=True, metavar="x,y,z", help="target position [m]")
    c.add_argument("--x-dir", type=float_list(3, "--x-dir"), required=True, metavar="ux,uy,uz",
                   help="foot x direction (any non-zero length)")
    c.add_argument("--point", choices=POINT_CHOICES, default="mid", help="which foot point --p is (default mid)")
    c.add_argument("--ignore-limits", action="store_true", help="return the analytic solution even if it violates "
                   "the joint limits (including the knee-dependent ankle range)")
    add_json_flag(c)
    c.set_defaults(func=_ik)

    c = cmds.add_parser("actuator", help="DH joint <-> actuator (motor) space",
                        description="Convert one leg's DH angles to BEAR motor angles (--theta) or back (--phi), "
                        "eqs. 2.114-2.115; also prints velocity_map V (thetadot = V phidot, eq. 2.116/2.117) and "
                        "torque_map V^T (actuator torque = V^T joint torque, eq. 2.118/2.119).")
    c.add_argument("--leg", choices=LEG_CHOICES, required=True)
    g = c.add_mutually_exclusive_group(required=True)
    g.add_argument("--theta", type=float_list(5, "--theta"), metavar="t1,..,t5", help="DH angles [rad]")
    g.add_argument("--phi", type=float_list(5, "--phi"), metavar="p1,..,p5", help="motor angles [rad]")
    add_json_flag(c)
    c.set_defaults(func=_actuator)

    c = cmds.add_parser("check", help="cross-check closed form, pinocchio and MuJoCo (exit 1 on disagreement)",
                        description="At random states: closed-form FK vs pinocchio vs MuJoCo, Jacobians and their "
                        "derivatives vs finite differences, whole-body Jacobians vs pinocchio, mass matrix pinocchio "
                        "vs MuJoCo, total mass, IK and actuator round trips, and the configured stand pose. Exit code "
                        "1 if any check is outside its tolerance.")
    c.add_argument("--n", type=_positive_int, default=100, help="number of random states (default 100)")
    c.add_argument("--seed", type=int, default=0)
    add_json_flag(c)
    c.set_defaults(func=_check)

    c = cmds.add_parser("stand", help="compute the standing pose with the IK",
                        description="Standing pose: base upright, feet flat under the hips, CoM above the mid-feet at "
                        "--com-height above the soles (default: gait.toml bruce.walk.com_height). Prints the DH angles "
                        "(both legs equal) and the resulting CoM/feet metrics.")
    c.add_argument("--com-height", type=_positive_float_arg, default=None, help="CoM height above the soles [m]")
    add_json_flag(c)
    c.set_defaults(func=_stand)


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v <= 0:
        raise argparse.ArgumentTypeError(f"must be > 0: {text!r}")
    return v


def _positive_float_arg(text: str) -> float:
    from bruce.cli.common import positive_float

    return positive_float(text)


def _leg(args) -> str:
    return "r" if args.leg == "right" else "l"


def _fmt(v) -> str:
    import numpy as np

    return "[" + ", ".join(f"{x: .6f}" for x in np.ravel(v)) + "]"


def _params(args) -> int:
    from bruce.config import LINK_NAMES, load_robot
    from bruce.enums import LEGS
    from bruce.model.arms import load_arms

    r = load_robot()
    k = r.kin
    out: dict = {f: getattr(k, f) for f in ("hx", "hy", "hz", "d2", "a3", "a4", "a5", "a_toe", "a_heel")}
    out["mass_total"] = r.mass_total
    arms = load_arms(r) if r.arms else None
    # the robot's actuators: 10 BEAR leg joints and the 6 Dynamixel arm joints, whatever arms model the
    # controllers use (lumped into the torso, or bodies locked at their posture)
    out["n_leg_joints"] = len(LEGS) * len(LINK_NAMES)
    out["n_arm_joints"] = len(arms.names) if arms is not None else 0
    out["n_actuated"] = out["n_leg_joints"] + out["n_arm_joints"]
    out["arms_model"] = arms.model if arms is not None else None
    if args.json:
        print_json(out)
    else:
        for key, val in out.items():
            if isinstance(val, float):
                print(f"{key:12s} {val:.6f} {'kg' if key == 'mass_total' else 'm'}")
            else:
                print(f"{key:12s} {val}")
    return 0


def _fk(args) -> int:
    from bruce.config import load_robot
    from bruce.model.kinematics import fk

    out = fk(load_robot(), _leg(args), args.theta)
    if args.json:
        print_json(out)
    else:
        for key in ("toe", "mid", "heel", "ankle"):
            print(f"{key:6s} {_fmt(out[key])} m")
        print(f"R      {_fmt(out['R'][0])}\n       {_fmt(out['R'][1])}\n       {_fmt(out['R'][2])}")
    return 0


def _ik(args) -> int:
    from bruce.config import load_robot
    from bruce.model.ik import ik

    theta = ik(load_robot(), _leg(args), args.p, args.x_dir, args.point, check_limits=not args.ignore_limits)
    if args.json:
        print_json({"theta": theta})
    else:
        print(f"theta {_fmt(theta)} rad")
    return 0


def _actuator(args) -> int:
    from bruce.model import actuator as act

    leg = _leg(args)
    if args.theta is not None:
        out = {"phi": act.actuator_from_joint(leg, args.theta)}
    else:
        out = {"theta": act.joint_from_actuator(leg, args.phi)}
    out["velocity_map"] = act.velocity_map(leg)
    out["torque_map"] = act.torque_map(leg)
    if args.json:
        print_json(out)
    else:
        for key, val in out.items():
            if key in ("phi", "theta"):
                print(f"{key} {_fmt(val)} rad")
            else:
                print(key)
                for row in val:
                    print("  " + _fmt(row))
    return 0


def _check(args) -> int:
    from bruce.config import load_robot
    from bruce.control.dcm.params import load_gait
    from bruce.model.check import run_check

    res = run_check(load_robot(), n=args.n, seed=args.seed, com_height=load_gait("bruce.walk").com_height)
    if args.json:
        print_json(res)
    else:
        for name, c in res["checks"].items():
            tol = "" if c["tol"] is None else f" (tol {c['tol']:g})"
            val = c["value"] if isinstance(c["value"], str) else f"{c['value']:.3g}"
            print(f"{'ok  ' if c['ok'] else 'FAIL'} {name:22s} {val}{tol}")
        print("all checks passed" if res["ok"] else "SOME CHECKS FAILED")
    return 0 if res["ok"] else 1


def _stand(args) -> int:
    from bruce.config import load_robot
    from bruce.control.dcm.params import load_gait
    from bruce.model.stand import stand_metrics, stand_pose

    h = args.com_height if args.com_height is not None else load_gait("bruce.walk").com_height
    r = load_robot()
    theta = stand_pose(r, h)
    out = {"theta": theta, "com_height_target": h, **stand_metrics(r, theta)}
    if args.json:
        print_json(out)
    else:
        print(f"stand theta {_fmt(theta)} rad (both legs, DH)")
        for key in ("com", "mid_r", "mid_l"):
            print(f"{key:6s} {_fmt(out[key])} m")
        print(f"CoM height above soles {out['com_height']:.4f} m, offset x {out['com_offset_x']:.2e} m")
    return 0
