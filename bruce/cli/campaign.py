"""``bruce campaign``: Monte-Carlo and grid campaigns of simulation runs on Dask (``docs/campaigns.md``).

``run FILE.toml --out DIR``: every run of the campaign file (the inline runner, one process per run, deterministic)
on the workers of an embedded local cluster (``--workers N``) or of a running Dask scheduler (``--scheduler
tcp://HOST:PORT``, e.g. ``dask scheduler`` + ``dask worker`` on other machines, or a dask-jobqueue SLURM/PBS
cluster). Writes ``DIR/results.parquet`` (one row per run) and ``DIR/summary.json``; rerunning skips finished runs.
``plot DIR --out FILE.png``: the survival map.

Also here: :func:`add_engine_args` / :func:`engine_map`, the ``--workers/--scheduler`` options of the other commands
whose loops are independent evaluations (``bruce rom region``, ``bruce gains optimize``, ``bruce sysid``).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from bruce.cli.common import output_file, positive_int, print_json
from bruce.errors import UserError


def _address(text: str) -> str:
    if not text.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")) or ":" not in text.split("//", 1)[1]:
        raise argparse.ArgumentTypeError(f"expected tcp://HOST:PORT, got {text!r}")
    return text


def add_engine_args(p: argparse.ArgumentParser, default_doc: str) -> None:
    """``--workers N | --scheduler tcp://HOST:PORT`` (mutually exclusive)."""
    g = p.add_mutually_exclusive_group()
    g.add_argument("--workers", type=positive_int, metavar="N",
                   help=f"evaluate on an embedded Dask cluster of N worker processes ({default_doc})")
    g.add_argument("--scheduler", type=_address, metavar="tcp://HOST:PORT",
                   help="evaluate on the workers of a running Dask scheduler")


def _require_dask(what: str) -> None:
    try:
        import distributed  # noqa: F401  (heavy optional package: checked only when asked for)
    except ImportError:
        raise UserError(f"{what} needs Dask: pip install -e \".[campaign]\"") from None


@contextlib.contextmanager
def engine_map(args: argparse.Namespace) -> Iterator[Callable[[Callable[[Any], Any], Any], list[Any]] | None]:
    """The ``map_fn`` for a command's loop: ``None`` (the loop's own serial map, no Dask) unless ``--workers`` or
    ``--scheduler`` is given."""
    if getattr(args, "workers", None) is None and getattr(args, "scheduler", None) is None:
        yield None
        return
    _require_dask("--workers/--scheduler")
    from bruce.campaign.engine import client_map, dashboard_link, open_client

    with open_client(args.workers, args.scheduler) as client:
        link = dashboard_link(client)
        if link:
            sys.stderr.write(f"dask dashboard: {link}\n")
        yield client_map(client)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="Monte-Carlo / grid campaigns of simulation runs on Dask (results table, "
                       "survival map)", description=__doc__.split("\n\nAlso here:")[0])
    p.set_defaults(_parser=p)
    s = p.add_subparsers(dest="campaign_cmd", metavar="<subcommand>", parser_class=type(p))
    r = s.add_parser("run", help="run (or resume) a campaign file",
                     description="Run every run of FILE.toml not yet in DIR; one row per run in DIR/results.parquet, "
                     "the summary in DIR/summary.json (docs/campaigns.md). Exit 0 when every run has a row.")
    r.add_argument("file", metavar="FILE.toml", help="campaign file")
    r.add_argument("--out", required=True, metavar="DIR", help="results folder (created; rerun to resume)")
    add_engine_args(r, "default: one per core")
    r.add_argument("--retry-failed", action="store_true",
                   help="also rerun the runs recorded as failed (they raised, e.g. a configuration error since fixed)")
    r.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    r.set_defaults(func=cmd_run)
    q = s.add_parser("plot", help="survival map of a campaign's results",
                     description="Survival map: push angle vs force (polar), survival by gait phase at the push, and "
                     "velocity tracking when velocities were sampled.")
    q.add_argument("dir", metavar="DIR", help="results folder of bruce campaign run")
    q.add_argument("--out", type=output_file, required=True, metavar="FILE.png", help="figure to write (PNG/PDF/SVG by extension)")
    q.set_defaults(func=cmd_plot)


def human_summary(s: dict[str, Any]) -> str:
    ci = s["survival_rate_ci95"]
    rate = (f"{100 * s['survival_rate']:.1f} % (95 % CI {100 * ci[0]:.1f}-{100 * ci[1]:.1f} %)"
            if s["survival_rate"] is not None else "-")
    lines = [f"campaign {s['name']}: {s['finished']}/{s['runs']} runs finished, {s['completed']} completed, "
             f"{s['survived']} survived: survival rate {rate}"]
    for k, v in s["failures"].items():
        lines.append(f"  {k}: {v}")
    lines.append(f"  results: {s['out']}/results.parquet, {s['out']}/summary.json")
    return "\n".join(lines)


def _interrupt(signum: int, frame: Any) -> None:
    raise KeyboardInterrupt


def cmd_run(args: argparse.Namespace) -> int:
    from bruce.campaign.spec import load_campaign

    camp = load_campaign(args.file)
    _require_dask("bruce campaign run")
    from bruce.campaign.engine import dashboard_link, open_client, run_campaign, terminal_progress

    # SIGTERM (a batch system's stop, kill) ends the campaign like Ctrl-C: the table and summary are written, the
    # local cluster is shut down; rows.jsonl already holds every finished run
    signal.signal(signal.SIGTERM, _interrupt)
    with open_client(args.workers, args.scheduler) as client:
        link = dashboard_link(client)
        n = len(client.scheduler_info()["workers"])
        sys.stderr.write(f"campaign {camp.name}: {camp.runs} runs on {n} worker{'s' if n != 1 else ''}"
                         + (f", dashboard {link}" if link else " (no dashboard: pip install bokeh for one)") + "\n")
        summary = run_campaign(camp, args.out, client, progress=terminal_progress(),
                               retry_failed=args.retry_failed)
    if args.json:
        print_json(summary)
    else:
        print(human_summary(summary))
    return 0 if summary["finished"] >= summary["runs"] else 1


def cmd_plot(args: argparse.Namespace) -> int:
    from bruce.campaign.plot import plot_campaign
    from bruce.campaign.results import read_table

    table = read_table(args.dir)
    try:
        name = json.loads((Path(args.dir) / "campaign.json").read_text()).get("name", "")
    except (OSError, ValueError):
        name = ""
    try:
        plot_campaign(table, args.out, name)
    except (OSError, ValueError) as e:
        raise UserError(f"cannot write {args.out}: {e}") from None
    print(f"survival map written to {args.out}")
    return 0
