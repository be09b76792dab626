"""``bruce view``: a local web page (viser) showing the robot live from the blackboard or from a recording."""

from __future__ import annotations

import argparse

from bruce.cli.common import Parser, positive_float
from bruce.errors import UserError

DEFAULT_PLOTS = ("state.p_wcom[2]", "state.dcm[1]", "plan.phase")


def add_viz_arguments(p: argparse.ArgumentParser, default_port: int, default_nice: int = 10) -> None:
    """``--robot``, ``--host``, ``--port``, ``--nice``: shared by ``bruce view`` and ``bruce foxglove``."""
    p.add_argument("--robot", default=None, metavar="NAME",
                   help="namespace of the stack to show (default: the name in config/robot.toml)")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default 127.0.0.1, loopback only; 0.0.0.0 exposes it to the network)")
    p.add_argument("--port", type=int, default=default_port, help=f"TCP port (default {default_port})")
    p.add_argument("--nice", type=int, default=default_nice,
                   help="raise this process's nice value by N so it yields the CPU to the control loops "
                   f"(default {default_nice})")
    p.add_argument("--json", action="store_true",
                   help="when it stops, print one JSON object (its URL, what it showed, for how long, what it sent) "
                   "on stdout; the start line goes to stderr")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("view", help="web view of the robot (live blackboard or --replay FILE.mcap)",
                       description="Serve a local web page (viser) showing BRUCE at the estimated pose with feet, "
                       "CoM, DCM, planned footholds, swing targets, contacts, the support polygon and live plots. "
                       "The arms move with the arms segment when the stack has arm servos, else they are shown at "
                       "the held posture. It only reads the blackboard. Open the printed URL in a browser.")
    add_viz_arguments(p, 8080)
    p.add_argument("--replay", default=None, metavar="FILE.mcap",
                   help="show a recording (bruce shm record) instead of the live blackboard: play/pause/seek")
    p.add_argument("--plot", action="append", default=None, metavar="SEG.FIELD[i]",
                   help=f"plot a scalar field (repeatable; default {' '.join(DEFAULT_PLOTS)})")
    p.add_argument("--window", type=positive_float, default=10.0, help="plot window [s] (default 10)")
    p.add_argument("--rate", type=positive_float, default=30.0, help="scene updates per second (default 30)")
    p.add_argument("--duration", type=positive_float, default=None,
                   help="serve for this many seconds then exit (default: until Ctrl-C)")
    p.set_defaults(func=run_view, _parser=p)


def require_viz(module: str) -> None:
    """UserError with the install line if an optional [viz] package is missing."""
    import importlib.util

    if importlib.util.find_spec(module) is None:
        raise UserError(f"{module} is not installed: pip install -e '.[viz]'")


def lower_priority(n: int) -> None:
    import os

    if n > 0:
        try:
            os.nice(n)
        except OSError:
            pass


def wait_until_stopped(stop, duration: float | None) -> None:
    """Block until Ctrl-C/SIGTERM or ``duration`` seconds; sets ``stop``."""
    import signal

    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        stop.wait(duration)
    except KeyboardInterrupt:
        pass
    stop.set()


def run_view(args: argparse.Namespace) -> int:
    import contextlib
    import os
    import sys
    import threading
    import time

    from bruce.cli.common import print_json

    from bruce.config import load_robot
    from bruce.viz.fields import parse_field

    require_viz("viser")
    plots = [parse_field(f) for f in (args.plot or DEFAULT_PLOTS)]
    if args.replay is not None and not os.path.exists(args.replay):
        raise UserError(f"{args.replay}: no such file")
    if not 0 <= args.port < 65536:
        raise UserError(f"--port {args.port}: must be 0..65535 (0: any free port)")
    robot = load_robot()
    lower_priority(args.nice)

    import viser

    from bruce.viz import view
    from bruce.viz.source import LiveSource, ReplaySource

    source = ReplaySource(args.replay) if args.replay else None
    # viser writes its own banner on stdout: with --json stdout carries only the JSON object
    quiet = contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext()
    try:
        with quiet:
            server = viser.ViserServer(host=args.host, port=args.port, verbose=False)
    except OSError as e:
        raise UserError(f"cannot listen on {args.host}:{args.port}: {e}") from None
    app = view.ViewApp(robot, server, plots, args.window, source.duration if source else None)
    if source is None:
        ns = args.robot or robot.name
        source = LiveSource(ns)
        loop, what = view.run_live, f"robot {ns!r}"
    else:
        loop, what = view.run_replay, args.replay
    stop = threading.Event()
    th = threading.Thread(target=loop, args=(app, source, args.rate, stop), daemon=True, name="view-update")
    th.start()
    url = f"http://{args.host}:{server.get_port()}/"
    print(f"bruce view: {url} ({what}); Ctrl-C stops", file=sys.stderr if args.json else sys.stdout, flush=True)
    t0 = time.monotonic()
    wait_until_stopped(stop, args.duration)
    th.join(timeout=2.0)
    source.close()
    with contextlib.redirect_stdout(sys.stderr) if args.json else contextlib.nullcontext():
        server.stop()
    if args.json:
        print_json({"url": url, "source": what, "seconds": round(time.monotonic() - t0, 3),
                    "clients_at_end": len(server.get_clients())})
    sys.stdout.flush()
    return 0
