"""``bruce teleop``: a keyboard cockpit in the terminal for a running stack.

It writes the ``user`` segment, through the same validation as ``bruce shm set``
(:func:`bruce.shm.schemas.validate_user_update`), and shows the robot's state and loop health. The arm keys write
the operator's ``arms_command`` segment instead (issue 25; it exists when the stack has arm servos: arm bodies in
the simulator, or the hardware's Dynamixels), validated the same way, opened for each write like ``bruce shm set``
so that both can be used side by side. The e-stop key also
latches the stack's e-stop (:mod:`bruce.shm.estop`), which only ``bruce shm estop --reset`` releases. Before every
write it checks that its stack is still there (a live writer in the namespace, its ``user`` segment not replaced) and
says so instead of writing into a dead segment.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from bruce.cli.gamepad import mapper_for, open_gamepad

KEYS = """keys: enter walk/stand   space STOP (zero velocity, stand)   w/s vx +-   a/d vy +-   q/e yaw rate +-
      r/f CoM height +-   i/k torso pitch +-   j/l torso roll +-   g next gait (walk run hop1 hop2 dance)
      0 damping   1 stand mode   x e-stop (latched: `bruce shm estop --reset` releases it)   Esc/Ctrl-C quit
      arms (stacks with arm servos): 7 held posture   8 forward   9 up   [/] shoulders back/forward
      -/= elbows straighter/more bent"""

ARM_POSES = {"8": ("forward", (math.pi / 2, math.pi / 2, 0.0)), "9": ("up", (0.0, -math.pi / 2, 0.0))}
"""Preset arm poses: right arm shoulder pitch, shoulder roll, elbow [rad]; the left arm is the mirror image (its
joint frames are the right's mirrored, config/robot.toml [arms], so each left angle is minus the right one).
Forward: both upper arms level in front, elbows straight; up: raised sideways to vertical (shoulder roll at its
limit). Key 7 is the configured held posture ``[arms] hold`` (``active`` 0)."""

ARM_STEPS = {"[": (0, -0.1), "]": (0, 0.1), "-": (2, -0.1), "=": (2, 0.1)}
"""Nudges: key -> (joint within an arm: 0 shoulder pitch, 2 elbow; step [rad] for the right arm, mirrored left)."""

ARM_KEYS = ("7", *ARM_POSES, *ARM_STEPS)
MIRROR = np.array([1.0, 1.0, 1.0, -1.0, -1.0, -1.0])
"""Right arm angles to both arms' (the ``arms`` / ``arms_command`` joint order, right arm first)."""

STEPS = {"w": ("vx", 0.05), "s": ("vx", -0.05), "a": ("vy", 0.05), "d": ("vy", -0.05), "q": ("yaw_rate", 0.1),
         "e": ("yaw_rate", -0.1), "r": ("dz_com", 0.005), "f": ("dz_com", -0.005), "i": ("pitch", 0.02),
         "k": ("pitch", -0.02), "j": ("roll", 0.02), "l": ("roll", -0.02)}


def apply_key(key: str, cur: dict) -> dict:
    """The requested user fields after pressing ``key`` (no validation here; the caller validates)."""
    new = dict(cur)
    if key in STEPS:
        f, d = STEPS[key]
        new[f] = round(cur.get(f, 0.0) + d, 6)
    elif key in ("\r", "\n"):
        new["walk"] = 0 if cur.get("walk") else 1
    elif key == " ":
        new.update(walk=0, vx=0.0, vy=0.0, yaw_rate=0.0)
    elif key == "0":
        new.update(mode="damping", walk=0, vx=0.0, vy=0.0, yaw_rate=0.0)
    elif key == "1":
        new.update(mode="stand", estop=0)
    elif key == "x":
        new.update(estop=1, walk=0, vx=0.0, vy=0.0, yaw_rate=0.0)
    elif key == "g":                    # cycle through the named gaits (the stack switches at a touchdown / stop)
        from bruce.control.gaits import GAIT_NAMES

        new["gait"] = int(cur.get("gait", 0)) % len(GAIT_NAMES) + 1
    return new


def apply_arm_key(key: str, goals: np.ndarray, hold: np.ndarray, lower: np.ndarray,
                  upper: np.ndarray) -> tuple[int, np.ndarray, str]:
    """``(active, goals [rad] (6), label)`` after pressing arm key ``key`` with the arms at ``goals`` now: the held
    posture ``hold`` (active 0), a preset of :data:`ARM_POSES` or a nudge of :data:`ARM_STEPS`, clamped into the
    joint limits ``lower``/``upper`` (no other validation here; the caller validates)."""
    if key == "7":
        return 0, np.array(hold, float), "held"
    if key in ARM_POSES:
        name, right = ARM_POSES[key]
        return 1, np.clip(MIRROR * np.tile(right, 2), lower, upper), name
    joint, step = ARM_STEPS[key]
    delta = np.zeros(6)
    delta[[joint, 3 + joint]] = step
    return 1, np.clip(np.asarray(goals, float) + MIRROR * delta, lower, upper), "moved"


def _keys_arg(text: str) -> str:
    """``--keys``: backslash escapes as in Python strings (``\\r`` is enter); a broken escape is one line."""
    try:
        return text.encode().decode("unicode_escape")
    except UnicodeDecodeError as e:
        raise argparse.ArgumentTypeError(f"bad escape in {text!r} ({e.reason}); use e.g. 'ww\\r'") from None


def gait_label(gid: int) -> str:
    from bruce.control.gaits import gait_name

    return gait_name(int(gid)) or "default"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("teleop", help="keyboard cockpit for a running stack (writes the user segment)",
                       description="Keyboard cockpit: walk/stop, velocity and yaw-rate steps within the user "
                       "segment's limits, CoM height and torso offsets, an always-available stop (space) and "
                       "e-stop (x), arm poses (the arms_command segment, when the stack has arm servos). Shows "
                       "state and loop health.\n\n" + KEYS)
    p.add_argument("--robot", metavar="NAME", help="namespace of the running stack (default: config robot name)")
    p.add_argument("--keys", type=_keys_arg, metavar="KEYS", help="non-interactive: apply these keys in order and exit (scripts, "
                   "tests), e.g. --keys 'ww\\r'")
    p.add_argument("--gamepad", nargs="?", const="", metavar="DEVICE",
                   help="also (or, without a terminal, only) take commands from a gamepad over evdev: left stick "
                        "vx/vy, right stick yaw rate, A walk/stand, B stop, Y next gait, X stand mode, Select "
                        "e-stop. DEVICE: an /dev/input/event* path (default: the first gamepad found)")
    p.set_defaults(func=run)


def _status_line(ns: str) -> str:
    from bruce.shm import Segment

    parts = []
    try:
        st = Segment.attach("state", None, namespace=ns)
        rec, _, _ = st.read()
        import numpy as np

        R = rec["R_wb"]
        tilt = float(np.degrees(np.arccos(np.clip(R[2, 2], -1, 1))))
        parts.append(f"CoM ({rec['p_wcom'][0]:+.2f}, {rec['p_wcom'][1]:+.2f}, {rec['p_wcom'][2]:.3f}) m  "
                     f"v ({rec['v_wcom'][0]:+.2f}, {rec['v_wcom'][1]:+.2f}) m/s  tilt {tilt:.1f} deg")
        st.close()
    except Exception as e:  # noqa: BLE001 - a display, never fatal
        parts.append(f"state: {e}")
    try:
        sup = Segment.attach("supervisor", None, namespace=ns)
        rec, _, _ = sup.read()
        names = [n.decode() for n in rec["name"][: int(rec["n_proc"])]]
        states = rec["state"][: int(rec["n_proc"])]
        parts.append("procs " + " ".join(f"{n}:{int(s)}" for n, s in zip(names, states)))
        sup.close()
    except Exception:  # noqa: BLE001
        parts.append("supervisor: not running")
    return " | ".join(parts)


def stack_gone(ns: str, w) -> str:
    """Why the stack this teleop drives is gone ("" if it is there): the user segment was replaced (a restart) or
    removed, or no process writes any segment of the namespace any more."""
    from bruce.shm.estop import stack_alive

    if w.is_orphaned():
        return "its user segment was removed or replaced (the stack stopped or restarted): restart teleop"
    if not stack_alive(ns):
        return f"no process of namespace {ns!r} is alive any more (the stack stopped)"
    return ""


def run(args: argparse.Namespace) -> int:
    from bruce.config import load_robot
    from bruce.enums import Source
    from bruce.errors import UserError
    from bruce.model.arms import load_arms
    from bruce.shm import Segment, SegmentNotFound, ShmError
    from bruce.shm import estop as estop_latch
    from bruce.shm.schemas import (ARM_JOINTS, ARMS_COMMAND, USER, sanitize_record, validate_update,
                                   validate_user_update)

    robot = load_robot()
    ns = args.robot or robot.name
    arms_cfg = load_arms(robot) if robot.arms else None
    interactive = args.keys is None
    pad = getattr(args, "gamepad", None)
    keyboard = interactive and sys.stdin.isatty()
    if interactive and not keyboard and pad is None:
        raise UserError("teleop needs a terminal (or use --keys for scripted input, or --gamepad)")
    gamepad = open_gamepad(pad or None) if interactive and pad is not None else None
    mapper = mapper_for(gamepad) if gamepad is not None else None
    try:
        cur_seg = Segment.attach("user", USER, namespace=ns)
        base, _, _ = cur_seg.read()
        cur_seg.close()
    except Exception:  # noqa: BLE001
        raise UserError(f"no running stack in namespace {ns!r} (start one with `bruce launch sim`)") from None
    estop_latch.require_stack(ns)
    base, _bad = sanitize_record(USER, base)  # never carry a NaN written through the API forward
    w = Segment.create("user", USER, namespace=ns, unlink_on_exit=False)
    fields = {f: (float(base[f]) if f not in ("walk", "estop", "gait") else int(base[f]))
              for f in ("walk", "vx", "vy", "yaw_rate", "dz_com", "roll", "pitch", "estop", "gait")}
    rec = base
    next_check = [0.0]

    def send(new: dict) -> tuple[dict, str]:
        nonlocal rec
        if int(new.get("estop", 0)) and not int(fields.get("estop", 0)):  # the e-stop key: latch it as well
            try:
                estop_latch.trigger(ns, "teleop e-stop key", Source.TELEOP)
            except ShmError as e:
                return fields, f"E-STOP NOT LATCHED: {e}"
        if time.monotonic() >= next_check[0]:  # checked at most every 0.2 s (it scans the namespace)
            gone = stack_gone(ns, w)
            if gone:
                return fields, f"STACK GONE: {gone}"
            next_check[0] = time.monotonic() + (0.0 if not interactive else 0.2)
        try:
            upd = validate_user_update(new, base=rec)
        except UserError as e:
            return fields, f"rejected: {e}"
        upd["t_ns"] = time.monotonic_ns()
        upd["source"] = int(Source.TELEOP)
        w.write(upd)
        rec = upd
        return {k: v for k, v in new.items() if k != "mode"}, "ok"

    arm_label = ["-"]

    def send_arms(key: str) -> str:
        """Apply arm key ``key`` to the current ``arms_command`` record and write it (read, validated, written and
        released each time, as ``bruce shm set`` does). Returns the message shown ("ok" or why not)."""
        if arms_cfg is None:
            return "rejected: config/robot.toml has no [arms] table"
        gone = stack_gone(ns, w)
        if gone:
            return f"STACK GONE: {gone}"
        try:
            cur = Segment.attach("arms_command", ARMS_COMMAND, namespace=ns)
        except SegmentNotFound:
            return ("rejected: the stack has no arms_command segment (no arm servos: robot.toml [arms] model = "
                    "\"lumped\" in simulation)")
        try:
            got, seq, _ = cur.read()
        finally:
            cur.close()
        base = sanitize_record(ARMS_COMMAND, got)[0] if seq > 0 else None
        goals = (np.array([float(base[n]) for n in ARM_JOINTS]) if base is not None and int(base["active"])
                 else np.array(arms_cfg.hold, float))
        active, goals, label = apply_arm_key(key, goals, arms_cfg.hold, arms_cfg.lower, arms_cfg.upper)
        try:
            upd = validate_update(ARMS_COMMAND, {"active": active, **dict(zip(ARM_JOINTS, goals.tolist()))}, base)
        except UserError as e:
            return f"rejected: {e}"
        upd["t_ns"] = time.monotonic_ns()
        upd["source"] = int(Source.TELEOP)
        try:
            aw = Segment.create("arms_command", ARMS_COMMAND, namespace=ns, unlink_on_exit=False)
        except ShmError as e:
            return f"rejected: {e}"
        try:
            aw.write(upd, t_ns=int(upd["t_ns"]))
        finally:
            aw.close(unlink=False)
        arm_label[0] = label
        return "ok"

    def press(key: str, fields: dict) -> tuple[dict, str]:
        """One key: an arm key writes ``arms_command``, any other the ``user`` segment."""
        if key in ARM_KEYS:
            return fields, send_arms(key)
        return send(apply_key(key, fields))

    try:
        if not interactive:
            msg = ""
            for key in args.keys:
                fields, msg = press(key, fields)
                if msg != "ok":
                    print(msg, file=sys.stderr)
            return 0 if msg in ("ok", "") else 2
        import select
        import termios
        import tty

        fd = sys.stdin.fileno() if keyboard else -1
        old = termios.tcgetattr(fd) if keyboard else None
        if keyboard:
            tty.setcbreak(fd)
        print(KEYS if gamepad is None else f"{KEYS}\ngamepad {gamepad.name!r} ({gamepad.path})")
        msg = ""
        inputs = ([sys.stdin] if keyboard else []) + ([gamepad] if gamepad is not None else [])
        try:
            while True:
                r, _, _ = select.select(inputs, [], [], 0.1)
                if sys.stdin in r:
                    key = sys.stdin.read(1)
                    if key == "\x1b":
                        break
                    fields, msg = press(key, fields)
                if gamepad is not None and gamepad in r:
                    for ev in gamepad.read():
                        act = mapper.event(ev.type, ev.code, ev.value)
                        if isinstance(act, str):
                            fields, msg = press(act, fields)
                        elif act:
                            fields, msg = send({**fields, **act})
                sys.stdout.write("\r\x1b[2K" + f"walk={fields.get('walk')} vx={fields.get('vx', 0):+.2f} "
                                 f"vy={fields.get('vy', 0):+.2f} wz={fields.get('yaw_rate', 0):+.2f} "
                                 f"gait={gait_label(fields.get('gait', 0))} arms={arm_label[0]} {msg} | "
                                 + _status_line(ns))
                sys.stdout.flush()
        except KeyboardInterrupt:
            pass
        finally:
            if keyboard:
                termios.tcsetattr(fd, termios.TCSADRAIN, old)
            if gamepad is not None:
                gamepad.close()
            send(apply_key(" ", fields))     # leave the robot standing still
            print()
    finally:
        w.close(unlink=False)
    return 0
