"""``bruce shm record``: record every segment of a namespace to MCAP (the recorder is :mod:`bruce.log.recorder`)."""

from __future__ import annotations

import argparse

from bruce.cli.common import add_json_flag, positive_float, print_json
from bruce.log.recorder import Recorder, run_recorder
from bruce.shm.errors import ShmError
from bruce.shm.names import check_part


def _segments_arg(text: str) -> list[str]:
    names = [s.strip() for s in text.split(",") if s.strip()]
    if not names:
        raise argparse.ArgumentTypeError("expected comma-separated segment names")
    try:
        return [check_part("segment", n) for n in names]
    except ShmError as e:
        raise argparse.ArgumentTypeError(str(e)) from None


def _add_record_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", metavar="FILE", help="MCAP file to write (overwritten)")
    p.add_argument("--duration", type=positive_float, metavar="S", help="stop after S seconds (default: Ctrl-C)")
    p.add_argument("--segments", type=_segments_arg, metavar="A,B", help="only these segments (default: all, "
                   "including segments created while recording)")
    p.add_argument("--compression", choices=("zstd", "lz4", "none"), default="zstd",
                   help="chunk compression (default zstd)")
    p.add_argument("--encoding", choices=("both", "raw", "protobuf"), default="both",
                   help="both (default): each segment as raw records (bruce.numpy, read by `bruce log`) and as "
                   "protobuf (plotted by Foxglove, Lichtblick, PlotJuggler; exact too); raw or protobuf: only one "
                   "(docs/recording.md)")
    p.add_argument("--priority", choices=("rt", "normal"), default="rt",
                   help="rt (default): the recorder's threads run SCHED_FIFO at priority 1, the lowest real-time "
                   "priority, so that a loaded machine does not make it miss writes (falls back to normal "
                   "without the permission); normal: ordinary scheduling")
    p.add_argument("--flush-interval", type=positive_float, default=1.0, metavar="S",
                   help="write a partial chunk after S seconds: at most this much is lost if the recorder is "
                   "killed (default 1)")


def register_shm(sub: argparse._SubParsersAction, parent: argparse.ArgumentParser) -> None:
    """The ``bruce shm record`` subcommand (hook of :mod:`bruce.cli.shm`)."""
    p = sub.add_parser("record", parents=[parent], help="record every segment of the namespace to MCAP",
                       description="Record every write of every segment of the namespace to an MCAP file, each "
                       "segment's schema (dtype, hash, units) embedded, sequence gaps counted. Ctrl-C (or "
                       "--duration) stops cleanly; a killed recorder leaves a file readable up to its last chunk. "
                       "Read it with `bruce log info|plot|export`.")
    _add_record_arguments(p)
    add_json_flag(p)
    p.set_defaults(func=_cmd_record)






def _cmd_record(args: argparse.Namespace) -> int:
    rec = Recorder(args.robot, args.file, args.segments, compression=args.compression,
                   flush_interval=args.flush_interval, encoding=args.encoding)
    res = run_recorder(rec, args.duration, status=True, priority=args.priority)
    if args.json:
        print_json(res)
    else:
        print(f"{res['path']}: {res['messages']} messages from {len(res['segments'])} segments in "
              f"{res['duration_s']:.1f} s, {res['gaps']} gaps")
        if res.get("failed"):
            print(f"RECORDING FAILED: {res['failed']}")
        for name, s in res["segments"].items():
            print(f"  {name:16s} {s['messages']:8d} msgs  gaps {s['gaps']}"
                  + (f"  restarts {s['restarts']}" if s["restarts"] else ""))
    return 0


