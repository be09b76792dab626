"""``bruce foxglove``: stream the blackboard to the Foxglove app (foxglove-sdk WebSocket server)."""

from __future__ import annotations

import argparse

from bruce.cli.common import Parser, positive_float
from bruce.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    from bruce.cli.view import add_viz_arguments

    p = sub.add_parser("foxglove", help="stream the blackboard to Foxglove (WebSocket, well-known schemas, URDF)",
                       description="Serve the blackboard of a running stack to the Foxglove app: open Foxglove, "
                       "'Open connection' -> Foxglove WebSocket -> ws://HOST:PORT. Topics: /state /plan /joints "
                       "/supervisor /user /arms (JSON, every record), /tf, /joint_states, /markers (foxglove schemas), "
                       "/robot_description (URDF from config, legs and arms; add a URDF layer in the 3D panel with "
                       "source 'topic' or URL package://bruce/robot.urdf). The arms move with the arms segment "
                       "when the stack has arm servos, else they are shown at the held posture. Read only.")
    # nice 0: forwarding every record needs prompt wake-ups; at nice 10 on a busy 2-core machine the state topic
    # carried ~22 % of a 500 Hz segment's records, at nice 0 ~87 % (see docs/dev/issue-13.md)
    add_viz_arguments(p, 8765, default_nice=0)
    p.add_argument("--tf-rate", type=positive_float, default=60.0,
                   help="rate of /tf, /joint_states and /markers [Hz] (default 60; records are sent at their own rate)")
    p.add_argument("--urdf-out", default=None, metavar="FILE",
                   help="also write the generated URDF to FILE (e.g. to load it in Foxglove from disk)")
    p.add_argument("--duration", type=positive_float, default=None,
                   help="serve for this many seconds then exit (default: until Ctrl-C)")
    p.set_defaults(func=run_foxglove, _parser=p)


def run_foxglove(args: argparse.Namespace) -> int:
    import sys
    import threading
    import time

    from bruce.cli.common import print_json

    from bruce.cli.view import lower_priority, require_viz, wait_until_stopped
    from bruce.config import load_robot

    require_viz("foxglove")
    if not 0 <= args.port < 65536:
        raise UserError(f"--port {args.port}: must be 0..65535 (0: any free port)")
    robot = load_robot()
    lower_priority(args.nice)

    from bruce.viz.foxglove_stream import FoxgloveStreamer

    ns = args.robot or robot.name
    try:
        fs = FoxgloveStreamer(robot, ns, args.host, args.port, args.tf_rate)
    except Exception as e:  # the SDK raises its own error type when the port is taken
        raise UserError(f"cannot serve on {args.host}:{args.port}: {e}") from None
    if args.urdf_out:
        with open(args.urdf_out, "w") as f:
            f.write(fs.urdf)
    url = f"ws://{args.host}:{fs.port}"
    print(f"bruce foxglove: {url} (robot {ns!r}); Ctrl-C stops", file=sys.stderr if args.json else sys.stdout,
          flush=True)
    stop = threading.Event()
    t0 = time.monotonic()
    wait_until_stopped(stop, args.duration)
    fs.stop()
    if args.json:   # records forwarded per segment topic while it ran
        print_json({"url": url, "robot": ns, "seconds": round(time.monotonic() - t0, 3), "records": dict(fs.counts)})
    return 0
