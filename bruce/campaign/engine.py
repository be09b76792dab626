"""The distributed engine: Dask clients (an embedded local cluster or an existing scheduler), the campaign loop and
a ``map`` for the other loops of independent evaluations (``bruce rom region``, ``bruce gains optimize``, sysid
sweeps), which take a ``map_fn`` and never import Dask themselves.

Fault tolerance is Dask's: a worker that dies mid-run has its tasks rescheduled on the others (up to the scheduler's
``distributed.scheduler.allowed-failures``; beyond that the run's row is ``lost`` and a rerun retries it). A run that
raises is caught on the worker (:func:`bruce.campaign.run.run_one`) and comes back as a ``failed`` row. Only this
client process writes the results folder, one row per run index, so a retried task never duplicates a row.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
import time
import urllib.request
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

from distributed import Client, LocalCluster, as_completed, get_worker

from bruce.campaign.results import ResultsDir
from bruce.campaign.run import run_one
from bruce.campaign.spec import Campaign
from bruce.errors import UserError

WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
"""One run = one core: the workers' numeric libraries must not each start a thread per core."""

CONNECT_TIMEOUT_S = 20.0
"""How long to try reaching a ``--scheduler`` before saying it is unreachable."""

TABLE_EVERY_S = 10.0
"""How often the parquet table and summary are rewritten while a campaign runs (rows.jsonl is written per row)."""


@contextlib.contextmanager
def open_client(workers: int | None = None, scheduler: str | None = None) -> Iterator[Client]:
    """A Dask client: on ``scheduler`` (``tcp://HOST:PORT``) if given, else on an embedded local cluster of
    ``workers`` single-threaded worker processes (default: the machine's cores)."""
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
        except (OSError, TimeoutError, ValueError) as e:
            raise UserError(f"--scheduler {scheduler}: cannot connect ({type(e).__name__}: {e})") from None
        try:
            yield client
        finally:
            client.close()
        return
    n = workers or os.cpu_count() or 1
    # a free port: several campaigns (or tests) on one machine must not fight over 8787; without bokeh installed
    # the port answers 404 and dashboard_link() says there is none
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                      silence_logs=logging.ERROR, env=WORKER_ENV) as cluster, Client(cluster) as client:
        yield client


def dashboard_link(client: Client) -> str | None:
    """The dashboard URL when the scheduler serves one (asked over HTTP: without bokeh the scheduler still lists a
    dashboard port, whose page only says that bokeh is missing)."""
    try:
        if "dashboard" not in client.scheduler_info().get("services", {}):
            return None
        link = client.dashboard_link
        with urllib.request.urlopen(link, timeout=2.0) as r:
            # without bokeh the page is only "Dask needs bokeh for the dashboard"
            return link if r.status == 200 and b"needs bokeh" not in r.read(4096) else None
    except Exception:  # no dashboard (404, refused, no info): no link rather than no campaign
        return None


def client_map(client: Client) -> Callable[[Callable[[Any], Any], Sequence[Any]], list[Any]]:
    """A ``map_fn(f, items) -> [f(x) for x in items]`` evaluated on the cluster (results in the items' order)."""

    def map_fn(f: Callable[[Any], Any], items: Sequence[Any]) -> list[Any]:
        items = list(items)
        if not items:
            return []
        return client.gather(client.map(f, items, pure=False))

    return map_fn


def _task(index: int, seed: int, fixed: dict[str, Any], inputs: dict[str, Any], model: str = "full") -> dict[str, Any]:
    """Worker side of one run: its row, plus the worker that ran it."""
    row = run_one(index, seed, fixed, inputs, model)
    try:
        w = get_worker()
        row["worker"] = str(w.name if w.name is not None else w.address)
    except ValueError:       # not on a worker (called directly)
        row["worker"] = ""
    return row


@dataclass
class Progress:
    """What the terminal shows: runs done (this campaign), survival so far, ETA from this session's pace."""

    total: int
    done: int
    survived: int
    completed: int
    started_done: int
    t0: float

    def line(self) -> str:
        el = time.monotonic() - self.t0
        new = self.done - self.started_done
        left = self.total - self.done
        eta = f"ETA {_fmt_s(el / new * left)}" if new and left else ("done" if not left else "ETA ?")
        rate = f"{100.0 * self.survived / self.completed:.1f} %" if self.completed else "-"
        return (f"campaign: {self.done}/{self.total} runs, survived {self.survived}/{self.completed} ({rate}), "
                f"{_fmt_s(el)} elapsed, {eta}")


def _fmt_s(s: float) -> str:
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s"


def terminal_progress(stream: TextIO = sys.stderr) -> Callable[[Progress], None]:
    """Progress on a terminal: one rewritten line on a tty, else a line per 5 % of the runs."""
    tty = stream.isatty()
    last = [-1]

    def show(p: Progress) -> None:
        if tty:
            stream.write("\r" + p.line() + ("\n" if p.done == p.total else ""))
        else:
            step = max(1, p.total // 20)
            if p.done // step == last[0] and p.done != p.total:
                return
            last[0] = p.done // step
            stream.write(p.line() + "\n")
        stream.flush()

    return show


def _row_stats(res: ResultsDir) -> tuple[int, int]:
    ok = [r for r in res.rows.values() if r["status"] == "ok"]
    return len(ok), sum(1 for r in ok if r["survived"])


def run_campaign(camp: Campaign, out: str, client: Client, progress: Callable[[Progress], None] | None = None,
                 on_row: Callable[[dict[str, Any]], None] | None = None, retry_failed: bool = False) -> dict[str, Any]:
    """Run every run of ``camp`` without a row in ``out`` on ``client``'s workers; returns the summary. Rows are
    durable as they come (``rows.jsonl``); the table and summary are rewritten every :data:`TABLE_EVERY_S` and at
    the end (also on Ctrl-C). ``retry_failed``: also rerun the runs whose row says the run raised."""
    res = ResultsDir(camp, out, retry_failed)
    todo = [i for i in range(camp.runs) if i not in res.done()]
    inputs = {i: camp.run_inputs(i) for i in todo}
    seeds = {i: camp.run_seed(i) for i in todo}
    completed, survived = _row_stats(res)
    prog = Progress(camp.runs, len(res.done() & set(range(camp.runs))), survived, completed,
                    len(res.done() & set(range(camp.runs))), time.monotonic())
    if progress:
        progress(prog)
    # the key names the campaign (digest) and the run: a task retried after a worker died is the same key, and the
    # client collects each key once
    keys = [f"bruce-campaign-{camp.name}-{camp.digest[:12]}-{i}" for i in todo]
    futs = client.map(_task, todo, [seeds[i] for i in todo], [camp.fixed] * len(todo), [inputs[i] for i in todo],
                      [camp.model] * len(todo), key=keys, pure=False)
    index_of = {f.key: i for f, i in zip(futs, todo)}
    last_table = time.monotonic()
    try:
        for fut in as_completed(futs):
            i = index_of[fut.key]
            try:
                row = fut.result()
            except Exception as e:      # the engine gave up (KilledWorker, ...): a lost row, retried on a rerun
                row = {"run": i, "seed": seeds[i], **{f"in.{k}": v for k, v in inputs[i].items()},
                       "status": "lost", "error": f"{type(e).__name__}: {e}", "survived": None}
            fut.release()
            if res.add(row):
                prog.done += 1
                if row["status"] == "ok":
                    prog.completed += 1
                    prog.survived += bool(row["survived"])
                if on_row:
                    on_row(row)
                if progress:
                    progress(prog)
            if time.monotonic() - last_table > TABLE_EVERY_S:
                res.write_table()
                res.write_summary()
                last_table = time.monotonic()
    finally:
        res.write_table()
        summary = res.write_summary()
    return summary
