"""``bruce log``: read recordings made by ``bruce shm record`` / ``--record`` (info, plot, export)."""

from __future__ import annotations

import argparse

from bruce.cli.common import add_json_flag, output_file, Parser, print_json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("log", help="recordings (MCAP): info, plot, export, repair",
                       description="Read an MCAP recording of the blackboard (bruce shm record, bruce sim --record): "
                       "summary, plots of fields over time, CSV export. Files cut short by a killed recorder are "
                       "read up to their last complete chunk. See docs/recording.md.")
    p.set_defaults(_parser=p)
    s = p.add_subparsers(dest="log_command", metavar="<subcommand>", parser_class=Parser)

    i = s.add_parser("info", help="segments, message counts, rates, sequence gaps, duration",
                     description="Summary of a recording: per segment the schema, message count, rate (over the "
                     "writer's time stamps, and over the recorder's clock), sequence gaps (writes the recorder "
                     "missed) and restarts; the total 'gaps' and the duration.")
    i.add_argument("file", metavar="FILE")
    add_json_flag(i)
    i.set_defaults(func=_cmd_info)

    pl = s.add_parser("plot", help="PNG plot of fields over time",
                      description="Plot fields over time, one panel per --field. A field is SEGMENT.FIELD (every "
                      "component of an array field) or SEGMENT.FIELD[i] / SEGMENT.FIELD[i,j] (one component).")
    pl.add_argument("file", metavar="FILE")
    pl.add_argument("--field", "-f", action="append", required=True, metavar="SEG.FIELD",
                    help="field to plot (repeatable), e.g. state.p_wb[2] or joints.q")
    pl.add_argument("--out", "-o", type=output_file, required=True, metavar="PNG", help="output image")
    pl.add_argument("--time", choices=("stamp", "log"), default="stamp",
                    help="x axis: the writer's time stamps (default; simulated time in a lockstep run) or the "
                    "recorder's clock")
    pl.add_argument("--title", help="figure title (default: the file name)")
    add_json_flag(pl)
    pl.set_defaults(func=_cmd_plot)

    e = s.add_parser("export", help="CSV export: one file per segment",
                     description="Write DIR/<segment>.csv (columns log_ns, seq, stamp_ns, then every field component "
                     "name[i][j]) and DIR/schemas.json (units and docs of every column).")
    e.add_argument("file", metavar="FILE")
    e.add_argument("--csv", required=True, metavar="DIR", help="output directory (created)")
    e.add_argument("--segments", metavar="A,B", help="only these segments")
    add_json_flag(e)
    e.set_defaults(func=_cmd_export)

    r = s.add_parser("repair", help="rewrite a file cut short by a crash into a complete MCAP",
                     description="Copy every readable record of FILE (all completed, CRC-valid chunks) into a new "
                     "complete MCAP with summary and index, so that seeking readers and MCAP tools open it.")
    r.add_argument("file", metavar="FILE")
    r.add_argument("--out", "-o", type=output_file, required=True, metavar="FIXED",
                   help="output MCAP (not FILE itself)")
    add_json_flag(r)
    r.set_defaults(func=_cmd_repair)


def _cmd_info(args: argparse.Namespace) -> int:
    from bruce.log.info import format_info, info
    from bruce.log.reader import read_log

    d = info(read_log(args.file, payload=False))
    if args.json:
        print_json(d)
    else:
        print(format_info(d))
    return 0


def _cmd_plot(args: argparse.Namespace) -> int:
    from bruce.log.fields import select
    from bruce.log.plot import plot_fields
    from bruce.log.reader import read_log

    log = read_log(args.file, sorted({f.split(".", 1)[0] for f in args.field}))
    for spec in args.field:  # check every field before drawing anything
        select(log, spec)
    labels = plot_fields(log, args.field, args.out, clock=args.time, title=args.title)
    if args.json:
        print_json({"out": args.out, "fields": args.field, "series": labels, "truncated": log.truncated})
    else:
        print(f"wrote {args.out} ({len(labels)} series)")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from bruce.errors import UserError
    from bruce.log.export import export_csv
    from bruce.log.reader import read_log

    segs = None
    if args.segments:
        segs = [x.strip() for x in args.segments.split(",") if x.strip()]
    log = read_log(args.file, segs)
    if segs:
        missing = [x for x in segs if x not in log.channels]
        if missing:
            raise UserError(f"{args.file}: no segment {', '.join(missing)} recorded")
    d = export_csv(log, args.csv)
    if args.json:
        print_json(d)
    else:
        for name, f in d["files"].items():
            print(f"{f['path']}: {f['rows']} rows, {f['columns']} columns")
    return 0


def _cmd_repair(args: argparse.Namespace) -> int:
    from bruce.log.repair import repair

    d = repair(args.file, args.out)
    if args.json:
        print_json(d)
    else:
        print(f"{d['output']}: {d['messages']} messages from {d['chunks'] - d['corrupt_chunks']} chunks"
              + (" (the input was complete)" if d["complete_input"] else "")
              + (f", {d['corrupt_chunks']} corrupt chunks dropped" if d["corrupt_chunks"] else ""))
    return 0
