"""``bruce bridge``: the blackboard over Zenoh (``zenoh``: run the bridge; ``send``: a remote ``user`` command;
``record``: record a remote robot to MCAP). See docs/bridge.md."""

from __future__ import annotations

import argparse
import signal
import sys
import time
from typing import Any

from bruce.cli.common import Parser, add_json_flag, positive_float, print_json
from bruce.errors import UserError


def _rate(text: str) -> float | None:
    if text.strip().lower() == "full":
        return None
    try:
        return positive_float(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected a rate in Hz > 0 or 'full', got {text!r}") from None


def _segments(text: str) -> tuple[str, ...]:
    segs = tuple(s.strip() for s in text.split(",") if s.strip())
    if not segs:
        raise argparse.ArgumentTypeError(f"expected a comma-separated list of segments, got {text!r}")
    return segs


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bridge", help="the blackboard over Zenoh: telemetry and remote commands",
                       description="Publish blackboard segments under bruce/<robot>/<segment> on Zenoh and, only "
                       "if allowed, accept remote `user` commands (docs/bridge.md).")
    p.set_defaults(_parser=p)
    s = p.add_subparsers(dest="bridge_command", metavar="<subcommand>", parser_class=Parser)

    z = s.add_parser("zenoh", help="run the bridge (until Ctrl-C / SIGTERM)",
                     description="Publish the chosen segments (each sample: the record with its sequence number "
                     "and time stamp; the schema under .../<segment>/schema). Listens on loopback only "
                     "(tcp/127.0.0.1:7447) unless --listen or --connect is given. Remote commands to `user` are "
                     "rejected unless --allow-commands; then they are validated like `bruce shm set`, dropped when "
                     "older than --deadline, and when no command came for --deadline the command returns to zero "
                     "velocity (vx = vy = yaw_rate = 0, walk = 0).")
    z.add_argument("--robot", default=None, metavar="NAME", help="namespace of the segments (default: the robot "
                   "name in config/robot.toml); also the <robot> of the keys")
    z.add_argument("--mode", choices=("peer", "client"), default=None,
                   help="Zenoh mode: peer or client (of a zenohd router given by --connect); default: the "
                   "--zenoh-config file's mode, else peer")
    z.add_argument("--connect", action="append", default=[], metavar="ENDPOINT",
                   help="connect to ENDPOINT (tcp/HOST:PORT; repeatable), e.g. a zenohd router")
    z.add_argument("--listen", action="append", default=[], metavar="ENDPOINT",
                   help="listen on ENDPOINT (repeatable; default tcp/127.0.0.1:7447 in peer mode without "
                   "--connect). tcp/0.0.0.0:7447 opens it to the network")
    z.add_argument("--zenoh-config", default=None, metavar="FILE",
                   help="a standard Zenoh JSON5 config file (TLS, user/password authentication, access control); "
                   "its endpoints are kept and --listen/--connect added. --allow-commands on a non-loopback "
                   "endpoint needs authentication there (docs/bridge.md)")
    z.add_argument("--segments", type=_segments, default=None, metavar="A,B,...",
                   help="segments to publish (default: every segment of the stack; missing ones are attached "
                   "when they appear)")
    z.add_argument("--rate", type=_rate, default=None, metavar="HZ|full",
                   help="publish at most HZ records a second per segment (the latest), or every record (full, "
                   "default)")
    z.add_argument("--allow-commands", action="store_true",
                   help="accept remote `user` commands (the bridge becomes the `user` writer while it runs)")
    z.add_argument("--deadline", type=positive_float, default=0.5, metavar="S",
                   help="commands older than S seconds are dropped; S seconds without a command -> zero velocity "
                   "(default 0.5)")
    z.add_argument("--rt-priority", type=int, default=0, metavar="N",
                   help="run the segment threads SCHED_FIFO at priority N (keep it below the control loops'; "
                   "needs root/CAP_SYS_NICE). Default 0: normal scheduling. Under CPU load a normally scheduled "
                   "bridge can miss records of a 500 Hz segment; see docs/bridge.md")
    z.add_argument("--duration", type=positive_float, default=None, metavar="S",
                   help="stop after S seconds (default: run until Ctrl-C / SIGTERM)")
    z.add_argument("--ready-fd", type=int, default=None, metavar="FD",
                   help="write 'ready' to file descriptor FD once running, then close it (supervisor protocol)")
    add_json_flag(z)
    z.set_defaults(func=_cmd_zenoh)

    sd = s.add_parser("send", help="send a `user` command to a remote bridge",
                      description="Send FIELD=VALUE to the `user` segment of a robot through its bridge (which "
                      "must run with --allow-commands). Prints the bridge's verdict; exit 2 if rejected. With "
                      "--repeat the command is re-sent at HZ for --duration seconds (a bridge returns to zero "
                      "velocity once the commands stop).")
    sd.add_argument("--remote", required=True, metavar="ENDPOINT", help="the bridge's endpoint (tcp/HOST:PORT)")
    sd.add_argument("--robot", default=None, metavar="NAME", help="robot name (default: the one that answers)")
    sd.add_argument("--zenoh-config", default=None, metavar="FILE",
                    help="Zenoh JSON5 config with our credentials (user/password or client certificate)")
    sd.add_argument("assignments", nargs="+", metavar="FIELD=VALUE")
    sd.add_argument("--repeat", type=positive_float, default=None, metavar="HZ", help="re-send at HZ")
    sd.add_argument("--duration", type=positive_float, default=1.0, metavar="S",
                    help="with --repeat: for S seconds (default 1)")
    sd.add_argument("--timeout", type=positive_float, default=3.0, metavar="S",
                    help="seconds to wait for the bridge (default 3)")
    add_json_flag(sd)
    sd.set_defaults(func=_cmd_send)

    rc = s.add_parser("record", help="record a remote robot to MCAP",
                      description="Subscribe to the segments a remote bridge publishes and write every sample to "
                      "an MCAP file (one channel per segment, the record bytes as published, the schema JSON as "
                      "the channel's schema). Stops after --duration or on Ctrl-C.")
    rc.add_argument("file", metavar="FILE")
    rc.add_argument("--remote", required=True, metavar="ENDPOINT")
    rc.add_argument("--robot", default=None, metavar="NAME")
    rc.add_argument("--zenoh-config", default=None, metavar="FILE",
                    help="Zenoh JSON5 config with our credentials (user/password or client certificate)")
    rc.add_argument("--segments", type=_segments, default=None, metavar="A,B,...",
                    help="segments to record (default: every segment the bridge publishes)")
    rc.add_argument("--duration", type=positive_float, default=None, metavar="S")
    rc.add_argument("--encoding", choices=("both", "raw", "protobuf"), default="both",
                    help="both (default): raw records (bruce.numpy) and protobuf (Foxglove, Lichtblick, "
                    "PlotJuggler); raw or protobuf: only one (docs/recording.md)")
    add_json_flag(rc)
    rc.set_defaults(func=_cmd_record)


def _cmd_zenoh(args: argparse.Namespace) -> int:
    from bruce.bridge.bridge import BridgeOptions, ZenohBridge
    from bruce.bridge.session import bridge_spec
    from bruce.shm.names import resolve_namespace

    robot = resolve_namespace(args.robot)
    spec = bridge_spec(args.mode, args.listen, args.connect, args.zenoh_config)
    sys.setswitchinterval(0.0005)  # a segment thread woken by a write gets the GIL within ~0.5 ms, not 5 ms
    bridge = ZenohBridge(BridgeOptions(robot, args.segments, args.rate, args.allow_commands, args.deadline, spec,
                                         args.rt_priority))
    # the main thread sleeps in sigtimedwait (no GIL wake-ups); SIGINT/SIGTERM/SIGUSR1 are blocked for every
    # thread started from here on, so they reach only this wait. SIGUSR1 is the local e-stop reset: only someone
    # on the robot allowed to signal this process can clear a remote e-stop
    stops = {signal.SIGINT, signal.SIGTERM}
    sigs = stops | {signal.SIGUSR1}
    old_mask = signal.pthread_sigmask(signal.SIG_BLOCK, sigs)
    try:
        bridge.start()
        try:
            where = spec.describe()
            rate = "full rate" if args.rate is None else f"<= {args.rate:g} Hz"
            cmds = f"commands allowed (deadline {args.deadline:g} s)" if args.allow_commands else "commands off"
            sys.stderr.write(f"bruce bridge: robot {robot}, {spec.mode} {where}; {len(bridge.segments)} segments "
                             f"at {rate}; {cmds}\n")
            # tests and launchers wait for this line; with --json stdout carries only the JSON summary
            print("ready", file=sys.stderr if args.json else sys.stdout, flush=True)
            if args.ready_fd is not None:
                import os

                os.write(args.ready_fd, b"ready\n")
                os.close(args.ready_fd)
            t_end = None if args.duration is None else time.monotonic() + args.duration
            while True:
                left = 3600.0 if t_end is None else t_end - time.monotonic()
                got = None if left <= 0 else signal.sigtimedwait(sigs, left)
                if got is not None and got.si_signo == signal.SIGUSR1:
                    user_seq = bridge.reset_estop()
                    sys.stderr.write(f"bruce bridge: local e-stop reset (user seq {user_seq})\n")
                    continue
                if left <= 0 or got is not None:
                    break
        finally:
            stats = bridge.stats()
            bridge.stop()
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, old_mask)
    if args.json:
        print_json(stats)
    return 0


def _parse_assignments(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        name, eq, value = item.partition("=")
        if not eq or not name.strip() or not value.strip():
            raise UserError(f"expected FIELD=VALUE, got {item!r}")
        out[name.strip()] = value.strip()
    return out


def _cmd_send(args: argparse.Namespace) -> int:
    from bruce.bridge.commands import CommandSender
    from bruce.bridge.remote import RemoteRobot

    fields: dict[str, Any] = _parse_assignments(args.assignments)
    for k, v in fields.items():  # numbers go as numbers (the bridge also accepts numeric strings and enum names)
        try:
            fields[k] = int(v) if v.lstrip("+-").isdigit() else float(v)
        except ValueError:
            pass
    with RemoteRobot(args.remote, args.robot, timeout=args.timeout, config_file=args.zenoh_config) as robot:
        info = robot.ls(timeout=args.timeout)[0]
        sender = CommandSender(robot.session, info["robot"])
        try:
            sender.wait_ready(args.timeout)
            ack = sender.send(fields, wait=args.timeout)
            n = 1
            if args.repeat is not None:
                period = 1.0 / args.repeat
                t_end = time.monotonic() + args.duration
                nxt = time.monotonic() + period
                while time.monotonic() < t_end:
                    time.sleep(max(0.0, nxt - time.monotonic()))
                    nxt += period
                    ack = sender.send(fields, wait=args.timeout)
                    n += 1
        finally:
            sender.close()
    if args.json:
        print_json({"robot": info["robot"], "sent": n, "ack": ack})
    else:
        print(f"{info['robot']}: accepted {n} command(s), user seq {ack.get('user_seq') if ack else '-'}")
    return 0


def _cmd_record(args: argparse.Namespace) -> int:
    from bruce.bridge.record import remote_record

    summary = remote_record(args.remote, args.file, robot=args.robot, segments=args.segments,
                            duration=args.duration, config_file=args.zenoh_config, encoding=args.encoding)
    if args.json:
        print_json(summary)
    else:
        counts = ", ".join(f"{k} {v['messages']}" for k, v in summary["segments"].items())
        print(f"{args.file}: {summary['messages']} messages from {summary['robot']} ({counts})")
    return 0
