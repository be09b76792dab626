"""``bruce shm ls|show|watch|record --remote ENDPOINT``: the blackboard views, through a robot's Zenoh bridge.

The shm CLI hands its parsed arguments over when ``--remote`` is given; the output has the same shape as the local
views (``--json`` objects carry ``"remote": ENDPOINT``). ``--robot`` names the remote namespace; without it the
first bridge that answers is used (not config/robot.toml's name: the laptop's config may name another robot).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any

from bruce.bridge.record import remote_record
from bruce.bridge.remote import RecordView, RemoteRobot
from bruce.jsonout import print_json
from bruce.shm.display import check_fields, format_record, record_json


def _robot(args: argparse.Namespace) -> Any:
    return RemoteRobot(args.remote, getattr(args, "robot", None))


def remote_ls(args: argparse.Namespace) -> int:
    with _robot(args) as rr:
        bridges = rr.ls()
    if args.json:
        print_json({"remote": args.remote, "robots": bridges} if len(bridges) > 1 else
                   {"remote": args.remote, "namespace": bridges[0]["robot"], "bridge": bridges[0]["bridge"],
                    "segments": bridges[0]["segments"]})
        return 0
    for b in bridges:
        cmds = b["bridge"]["commands"]
        print(f"namespace {b['robot']} via {args.remote} (bridge pid {b['bridge']['pid']}, commands "
              f"{'allowed' if cmds['enabled'] else 'off'})")
        rows = [("SEGMENT", "SCHEMA", "PID", "STATE", "SEQ", "AGE_MS", "BYTES", "PUBLISHED")]
        for e in b["segments"]:
            if "error" in e:
                rows.append((e["name"], "?", "-", "corrupt", "-", "-", "-", "-"))
                continue
            age = e.get("age_ms")
            rows.append((e["name"], f"{e['schema'] or 'ad-hoc'} v{e['schema_version']}", str(e["writer_pid"] or "-"),
                         e["state"] + (" orphan" if e.get("orphaned") else ""), str(e["seq"]),
                         "-" if age is None else f"{age:.1f}", str(e["payload_bytes"]),
                         "yes" if e.get("published") else "no"))
        widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
        for r in rows:
            print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    return 0


def _names(view: Any, fields: list[str] | None) -> list[str]:
    return check_fields(view, fields)


def remote_show(args: argparse.Namespace) -> int:
    with _robot(args) as rr:
        sch = rr.schema(args.segment)
        got = rr.get(args.segment)
    view = RecordView(sch)
    names = _names(view, args.field)
    if args.json:
        print_json({"segment": args.segment, "namespace": sch.robot, "remote": args.remote, "schema": sch.name,
                    "schema_version": sch.version, "seq": got.seq, "t_ns": got.t_ns,
                    "record": record_json(got.record, names)})
    else:
        print(f"bruce/{sch.robot}/{args.segment} via {args.remote}  schema {sch.name or 'ad-hoc'} v{sch.version}  "
              f"seq {got.seq}  t_ns {got.t_ns}")
        print("\n".join(format_record(view, got.record, names)))
    return 0


def remote_watch(args: argparse.Namespace) -> int:
    tty = sys.stdout.isatty()
    with _robot(args) as rr:
        sub = rr.subscribe(args.segment, maxlen=1)
        view = RecordView(sub.schema)
        names = _names(view, args.field)
        try:
            first = rr.get(args.segment)
        except Exception:  # noqa: BLE001 - nothing written yet: wait for samples
            first = None
        period = 1.0 / args.hz
        n = 0
        next_t = time.monotonic()
        try:
            while args.count == 0 or n < args.count:
                got = sub.latest() or first
                st = sub.stats()
                if got is None:
                    block = [f"bruce/{sub.schema.robot}/{args.segment} via {args.remote}: no record yet"]
                else:
                    age = (time.monotonic_ns() - got.t_recv_mono_ns) / 1e6
                    block = [f"bruce/{sub.schema.robot}/{args.segment} via {args.remote}  schema "
                             f"{sub.schema.name or 'ad-hoc'} v{sub.schema.version}  seq {got.seq}  t_ns {got.t_ns}  "
                             f"received {age:.0f} ms ago  samples {st['received']} gaps {st['gaps']}",
                             *format_record(view, got.record, names)]
                    if st["mismatched"]:
                        block.append(f"! {st['mismatched']} samples of another schema dropped: {st['errors'][-1]}")
                if getattr(args, "json", False):
                    print_json({"segment": args.segment, "namespace": sub.schema.robot, "remote": args.remote,
                                "schema": sub.schema.name, "schema_version": sub.schema.version,
                                "seq": None if got is None else got.seq, "t_ns": None if got is None else got.t_ns,
                                "received": st["received"], "gaps": st["gaps"], "mismatched": st["mismatched"],
                                "record": None if got is None else record_json(got.record, names)})
                elif tty:
                    sys.stdout.write("\x1b[H\x1b[J" + "\n".join(block) + "\n")
                else:
                    sys.stdout.write("\n".join(block) + "\n\n")
                sys.stdout.flush()
                n += 1
                next_t += period
                time.sleep(max(0.0, next_t - time.monotonic()))
        except KeyboardInterrupt:
            sys.stdout.write("\n")
    return 0


def remote_record_cmd(args: argparse.Namespace) -> int:
    """For a ``bruce shm record FILE --remote ENDPOINT`` subcommand (arguments ``file``, optional ``segments``,
    ``duration``, ``json``)."""
    segs = getattr(args, "segments", None)
    if isinstance(segs, str):
        segs = tuple(s for s in segs.split(",") if s)
    summary = remote_record(args.remote, getattr(args, "file", None) or args.path, robot=getattr(args, "robot", None),
                            segments=segs, duration=getattr(args, "duration", None),
                            encoding=getattr(args, "encoding", None) or "both")
    if getattr(args, "json", False):
        print_json(summary)
    else:
        print(f"{summary['file']}: {summary['messages']} messages from {summary['robot']}")
    return 0
