"""``bruce shm``: inspect and drive the shared-memory blackboard (ls, show, watch, set, reset).

Extensions: a module ``bruce/cli/shm_<name>.py`` (e.g. :mod:`bruce.cli.shm_record`) defining
``register_shm(subparsers, parent)`` adds its own subcommand (``parent`` is the parser holding ``--robot``; pass it
as ``parents=[parent]``). The recording issue adds ``record`` this way.
"""

from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
import time
from typing import Any

from bruce.cli.common import Parser, add_json_flag, positive_float, print_json
from bruce.errors import UserError


def _robot_parent() -> argparse.ArgumentParser:
    parent = argparse.ArgumentParser(add_help=False)
    parent.add_argument("--robot", default=None, metavar="NAME",
                        help="namespace (robot name) of the segments, /bruce.<NAME>.<segment>; default: the name "
                        "in config/robot.toml")
    return parent


def _nonneg_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not an integer: {text!r}") from None
    if v < 0:
        raise argparse.ArgumentTypeError(f"must be >= 0: {text!r}")
    return v


def _extensions() -> list[Any]:
    """Modules that add shm subcommands: every bruce.cli.shm_<name> module with a ``register_shm`` hook."""
    import bruce.cli

    mods = [importlib.import_module(f"bruce.cli.{info.name}")
            for info in sorted(pkgutil.iter_modules(bruce.cli.__path__), key=lambda m: m.name)
            if info.name.startswith("shm_")]
    return [m for m in mods if hasattr(m, "register_shm")]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("shm", help="the shared-memory blackboard: ls, show, watch, set, reset",
                       description="Inspect and drive the blackboard: one POSIX shared-memory segment per record "
                       "type, named /bruce.<robot>.<segment> (see docs/blackboard.md).")
    p.set_defaults(_parser=p)
    s = p.add_subparsers(dest="shm_command", metavar="<subcommand>", parser_class=Parser)
    parent = _robot_parent()

    ls = s.add_parser("ls", parents=[parent], help="list the segments of the namespace",
                      description="Every segment of the namespace: schema, writer pid and state (live / stale = "
                      "writer died / closed), sequence, age of the last write, write rate, size.")
    add_json_flag(ls)
    ls.add_argument("--window", type=positive_float, default=0.2, metavar="S",
                    help="seconds over which the write rate is measured (default 0.2)")
    _add_remote(ls)
    ls.set_defaults(func=_cmd_ls)

    show = s.add_parser("show", parents=[parent], help="print the current record of a segment",
                        description="The current record of SEG with units (for the stack's schemas).")
    show.add_argument("segment", metavar="SEG")
    show.add_argument("--field", "-f", action="append", metavar="F", help="only field F (repeatable)")
    add_json_flag(show)
    _add_remote(show)
    show.set_defaults(func=_cmd_show)

    watch = s.add_parser("watch", parents=[parent], help="live view of a segment (Ctrl-C exits)",
                         description="Refresh the record of SEG in the terminal until Ctrl-C.")
    watch.add_argument("segment", metavar="SEG")
    watch.add_argument("--field", "-f", action="append", metavar="F", help="only field F (repeatable)")
    watch.add_argument("--hz", type=positive_float, default=10.0, help="refresh rate (default 10)")
    watch.add_argument("--count", type=_nonneg_int, default=0, help="stop after N refreshes (default 0: never)")
    watch.add_argument("--json", action="store_true",
                       help="one JSON object per refresh (JSON Lines; the object of `bruce shm show --json`)")
    _add_remote(watch)
    watch.set_defaults(func=_cmd_watch)

    st = s.add_parser("set", parents=[parent], help="set fields of an operator-writable segment (user)",
                      description="Set FIELD=VALUE on an operator-writable segment (the `user` command). Values "
                      "are type- and range-checked; on any error nothing is written. Refused while a live process "
                      "writes the segment (one writer per segment). Enum fields take names or numbers.")
    st.add_argument("segment", metavar="SEG")
    st.add_argument("assignments", nargs="+", metavar="FIELD=VALUE")
    add_json_flag(st)
    st.set_defaults(func=_cmd_set)

    es = s.add_parser("estop", parents=[parent], help="latch the e-stop of the running stack (--reset releases it)",
                      description="Latch the stack's e-stop: every joint is damped, whoever writes the user segment "
                      "(teleop, a bridge), until `bruce shm estop --reset`. Refused (exit 2, nothing written) if no "
                      "stack runs in the namespace.")
    es.add_argument("--reset", action="store_true", help="release the latch (the deliberate local reset)")
    es.add_argument("--status", action="store_true", help="only print whether it is latched")
    es.add_argument("--reason", default="", metavar="TEXT", help="one line recorded with it")
    add_json_flag(es)
    es.set_defaults(func=_cmd_estop)

    rs = s.add_parser("reset", parents=[parent], help="remove stale segments (--all: every segment)",
                      description="Remove the segments whose writer is dead or closed (and unreadable ones). "
                      "--all removes every segment of the namespace, refusing while a live writer exists unless "
                      "--force.")
    rs.add_argument("--all", action="store_true", help="remove every segment of the namespace")
    rs.add_argument("--force", action="store_true", help="with --all: also remove segments with a live writer")
    add_json_flag(rs)
    rs.set_defaults(func=_cmd_reset)

    for mod in _extensions():
        mod.register_shm(s, parent)
    rec = s.choices.get("record")
    if rec is not None:  # `bruce shm record FILE --remote ENDPOINT`: through a Zenoh bridge (bruce.bridge.tools)
        _add_remote(rec)
        local = rec.get_default("func")
        rec.set_defaults(func=lambda a: _remote_record(a) if getattr(a, "remote", None) else local(a))


# ---------------------------------------------------------------------------------------------------- commands
def _namespace(args: argparse.Namespace) -> str:
    from bruce.shm.names import resolve_namespace

    return resolve_namespace(args.robot)


def _add_remote(p: argparse.ArgumentParser) -> None:
    """``--remote ENDPOINT``: the same view of another machine's blackboard through its Zenoh bridge
    (implemented in :mod:`bruce.bridge.tools`)."""
    p.add_argument("--remote", default=None, metavar="ENDPOINT",
                   help="view a remote robot through its Zenoh bridge (tcp/HOST:PORT, see docs/bridge.md)")


def _remote_record(args: argparse.Namespace) -> int:
    from bruce.bridge.tools import remote_record_cmd

    return remote_record_cmd(args)


def _cmd_ls(args: argparse.Namespace) -> int:
    if getattr(args, "remote", None):
        from bruce.bridge.tools import remote_ls

        return remote_ls(args)
    from bruce.shm.admin import scan
    from bruce.shm.backend import backend_name

    ns = _namespace(args)
    entries = scan(ns, window=args.window)
    safety = _safety_status(ns, entries)
    stack = _stack_status(ns, entries)
    if args.json:
        print_json({"namespace": ns, "backend": backend_name(), "segments": [e.to_json() for e in entries],
                    **safety, **stack})
        return 0
    if not entries:
        print(f"no segments in namespace {ns!r}")
        return 0
    rows = [("SEGMENT", "SCHEMA", "PID", "STATE", "SEQ", "AGE_MS", "RATE_HZ", "BYTES")]
    for e in entries:
        st = e.status
        if st is None:
            rows.append((e.name, "?", "-", e.state, "-", "-", "-", "-"))
            continue
        age = st.age_ms()
        rows.append((e.name, f"{st.schema or 'ad-hoc'} v{st.schema_version}", str(st.writer_pid or "-"),
                     st.writer_state + (" orphan" if st.orphaned else ""), str(st.seq),
                     "-" if age is None else f"{age:.1f}", "-" if e.rate_hz is None else f"{e.rate_hz:.1f}",
                     str(st.payload_bytes)))
    widths = [max(len(r[i]) for r in rows) for i in range(len(rows[0]))]
    print(f"namespace {ns} (seqlock backend: {backend_name()})")
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths)).rstrip())
    for e in entries:
        if e.status is None:
            print(f"{e.name}: {e.error}")
    if safety.get("estop", {}).get("latched"):
        print(f"E-STOP LATCHED ({safety['estop']['reason']}): `bruce shm estop --reset` releases it")
    hw = safety.get("hardware")
    if hw and hw["bringup"]:
        print(f"BRING-UP MODE: torque limits x{hw['torque_scale']:.2f} (robot on a stand, docs/safety.md)")
    if hw and hw["power_state"]:
        print(f"POWER: {hw['power_reason']}")
    if stack:
        st = stack["stack"]
        print(f"stack {st['state']}" + "".join(f"; FAULT {f['process']}: {f['kind']} ({f['text']})"
                                              for f in st["faults"]))
    return 0


def _stack_status(ns: str, entries: list) -> dict[str, Any]:
    """The supervisor's verdict (issue 18): stack state and each process's fault (overrun, fell, exited, stopped)."""
    from bruce.shm import Segment, ShmError
    from bruce.shm.schemas import SCHEMAS
    from bruce.enums import ProcState
    from bruce.threads.overrun import FaultKind

    if "supervisor" not in {e.name for e in entries if e.status is not None}:
        return {}
    try:
        seg = Segment.attach("supervisor", SCHEMAS["supervisor"], namespace=ns)
    except ShmError:
        return {}
    try:
        rec, seq, _ = seg.read()
    finally:
        seg.close()
    n = min(int(rec["n_proc"]), len(rec["name"]))
    faults = [{"process": rec["name"][i].decode(errors="replace"),
               "kind": FaultKind(int(rec["fault_code"][i])).name.lower(),
               "text": rec["fault_text"][i].decode(errors="replace")}
              for i in range(n) if int(rec["fault_code"][i]) in FaultKind._value2member_map_
              and int(rec["fault_code"][i])]
    return {"stack": {"state": ProcState(int(rec["stack_state"])).name.lower() if seq else "empty",
                      "faults": faults}}


def _safety_status(ns: str, entries: list) -> dict[str, Any]:
    """The e-stop latch and the hardware driver's bring-up / power state, when those segments exist."""
    from bruce.shm import Segment, ShmError
    from bruce.shm.schemas import ESTOP, HW_HEALTH

    out: dict[str, Any] = {}
    names = {e.name for e in entries if e.status is not None}
    for name, schema in (("estop", ESTOP), ("hw_health", HW_HEALTH)):
        if name not in names:
            continue
        try:
            seg = Segment.attach(name, schema, namespace=ns)
        except ShmError:
            continue
        try:
            rec, seq, _ = seg.read()
        finally:
            seg.close()
        if not seq:
            continue
        if name == "estop":
            out["estop"] = {"latched": bool(rec["latched"]), "reason": rec["reason"].decode(errors="replace")}
        else:
            out["hardware"] = {"bringup": bool(rec["bringup"]), "torque_scale": float(rec["torque_scale"]),
                               "power_state": int(rec["power_state"]),
                               "power_reason": rec["power_reason"].decode(errors="replace")}
    return out


def _open(args: argparse.Namespace):
    from bruce.shm import Segment

    return Segment.attach(args.segment, None, namespace=_namespace(args))


def _header_line(seg, seq: int, t_ns: int) -> str:
    st = seg.status()
    age = st.age_ms()
    return (f"/bruce.{seg.namespace}.{seg.name}  schema {st.schema or 'ad-hoc'} v{st.schema_version}  "
            f"writer {st.writer_pid or '-'} {st.writer_state}  seq {seq}  t_ns {t_ns}  "
            f"age {'-' if age is None else f'{age:.1f} ms'}")


def _record_object(seg, rec, seq: int, t_ns: int, names: list[str]) -> dict:
    """One read of a segment as ``shm show --json`` / ``shm watch --json`` print it."""
    from bruce.shm.display import record_json

    st = seg.status()
    return {"segment": seg.name, "namespace": seg.namespace, "schema": st.schema,
            "schema_version": st.schema_version, "writer_pid": st.writer_pid, "writer_state": st.writer_state,
            "seq": seq, "t_ns": t_ns, "age_ms": st.age_ms(), "record": record_json(rec, names)}


def _cmd_show(args: argparse.Namespace) -> int:
    if getattr(args, "remote", None):
        from bruce.bridge.tools import remote_show

        return remote_show(args)
    from bruce.shm.display import check_fields, format_record

    seg = _open(args)
    try:
        names = check_fields(seg, args.field)
        rec, seq, t_ns = seg.read()
        if args.json:
            print_json(_record_object(seg, rec, seq, t_ns, names))
        else:
            print(_header_line(seg, seq, t_ns))
            print("\n".join(format_record(seg, rec, names)))
    finally:
        seg.close()
    return 0


def _cmd_watch(args: argparse.Namespace) -> int:
    if getattr(args, "remote", None):
        from bruce.bridge.tools import remote_watch

        return remote_watch(args)
    from bruce.shm.display import check_fields, format_record

    seg = _open(args)
    tty = sys.stdout.isatty()
    try:
        names = check_fields(seg, args.field)
        period = 1.0 / args.hz
        n = 0
        next_t = time.monotonic()
        while args.count == 0 or n < args.count:
            rec, seq, t_ns = seg.read()
            block = [_header_line(seg, seq, t_ns), *format_record(seg, rec, names)]
            if args.json:
                print_json(_record_object(seg, rec, seq, t_ns, names))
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
    finally:
        seg.close()
    return 0


def _parse_assignments(items: list[str]) -> dict[str, str]:
    out: dict[str, str] = {}
    for item in items:
        name, eq, value = item.partition("=")
        name, value = name.strip(), value.strip()
        if not eq or not name or not value:
            raise UserError(f"expected FIELD=VALUE, got {item!r}")
        if name in out:
            raise UserError(f"field {name!r} given twice")
        out[name] = value
    return out


def _cmd_set(args: argparse.Namespace) -> int:
    from bruce.enums import Source
    from bruce.shm import Segment, SegmentNotFound, ShmError
    from bruce.shm.display import record_json
    from bruce.shm.estop import require_stack
    from bruce.shm.schemas import get_schema, sanitize_record, validate_update

    ns = _namespace(args)
    schema = get_schema(args.segment)
    updates = _parse_assignments(args.assignments)
    validate_update(schema, updates)  # a bad field or value: one line before anything else
    require_stack(ns)  # a namespace without a live stack (a typo): refused, nothing created
    try:
        cur = Segment.attach(args.segment, schema, namespace=ns)
    except SegmentNotFound:
        raise UserError(f"the running stack in namespace {ns!r} has no {args.segment!r} segment: refused, nothing "
                        "written") from None
    try:
        rec, seq, _t = cur.read()
        base = rec if seq > 0 else None
    finally:
        cur.close()
    if base is not None:
        base, bad = sanitize_record(schema, base)
        if bad:  # never carry an invalid field (a NaN written through the API) forward
            print(f"note: the current record had invalid {', '.join(bad)}; reset to the default", file=sys.stderr)
    new = validate_update(schema, updates, base)  # raises before anything is opened for writing
    new["t_ns"] = time.monotonic_ns()
    if "source" in (schema.dtype.names or ()):
        new["source"] = int(Source.CLI)
    try:
        w = Segment.create(args.segment, schema, namespace=ns, unlink_on_exit=False)
    except SegmentNotFound:
        raise
    except ShmError as e:
        hint = " (`bruce shm estop` e-stops whoever writes it)" if "already written" in str(e) else ""
        raise UserError(f"{e}{hint}") from None
    try:
        seq = w.write(new, t_ns=int(new["t_ns"]))
    finally:
        w.close(unlink=False)
    if args.json:
        print_json({"segment": args.segment, "namespace": ns, "seq": seq,
                    "record": record_json(new, list(schema.dtype.names or ()))})
    else:
        print(f"/bruce.{ns}.{args.segment} seq {seq}: " + ", ".join(f"{k}={record_json(new, [k])[k]}"
                                                                    for k in updates))
    return 0


def _cmd_estop(args: argparse.Namespace) -> int:
    from bruce.shm import estop

    ns = _namespace(args)
    if args.status:
        rec = estop.read(ns)
        latched = rec is not None and bool(rec["latched"])
        reason = "" if rec is None else rec["reason"].decode(errors="replace")
        if args.json:
            print_json({"namespace": ns, "latched": latched, "reason": reason})
        else:
            print(f"/bruce.{ns}.estop: {'LATCHED' if latched else 'released'}" + (f" ({reason})" if reason else ""))
        return 0
    if args.reset:
        rec = estop.release(ns, reason=args.reason or "reset by operator")
    else:
        rec = estop.trigger(ns, reason=args.reason or "bruce shm estop")
    if args.json:
        print_json({"namespace": ns, "latched": bool(rec["latched"]), "count": int(rec["count"])})
    else:
        state = "LATCHED: every joint damped until `bruce shm estop --reset`" if rec["latched"] else "released"
        print(f"/bruce.{ns}.estop: {state}")
    return 0


def _cmd_reset(args: argparse.Namespace) -> int:
    from bruce.shm.admin import reset

    if args.force and not args.all:
        raise UserError("--force only applies with --all")
    ns = _namespace(args)
    removed = reset(ns, everything=args.all, force=args.force)
    if args.json:
        print_json({"namespace": ns, "removed": [{"name": e.name, "state": e.state} for e in removed]})
    else:
        if not removed:
            print(f"nothing to remove in namespace {ns!r}")
        for e in removed:
            print(f"removed /bruce.{ns}.{e.name} ({e.state})")
    return 0
