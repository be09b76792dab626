"""A campaign's output folder: the rows as they come, the results table, the summary.

``DIR/campaign.json``  the campaign file's text and digest (a rerun with another file refuses to mix);
``DIR/rows.jsonl``     one JSON row per finished run, appended and fsynced as each run ends (a crash loses nothing
                       finished; a torn last line is ignored on resume);
``DIR/results.parquet`` the rows sorted by run index (rewritten atomically from ``rows.jsonl``);
``DIR/summary.json``   runs, completed, survived, survival rate with its 95 % Wilson interval, failures by cause.

Row ``status``: ``ok`` (the run finished: ``survived`` says whether BRUCE stayed up), ``failed`` (the run raised:
``error``; deterministic for a given installation, so a rerun keeps it unless asked to retry failed runs, e.g.
after fixing the configuration) or ``lost`` (the engine gave up on it, e.g. its workers kept dying; a rerun retries
it). A run's row in ``rows.jsonl`` may be followed by a later one of a retry: the last ``ok``/``failed`` one counts.
"""

from __future__ import annotations

import json
import math
import os
from collections import Counter
from pathlib import Path
from typing import Any, Iterable

from bruce.campaign.spec import Campaign
from bruce.errors import UserError

Z95 = 1.959963984540054
"""Two-sided 95 % standard normal quantile."""

_GROUPS = ("run", "seed", "status", "survived", "error", "in.", "sim.", "phase.", "worker", "wall_s", "versions.",
           "traceback")


def wilson_interval(k: int, n: int, z: float = Z95) -> tuple[float, float] | None:
    """Wilson score interval of a binomial proportion ``k / n`` (``None`` for ``n = 0``)."""
    if n == 0:
        return None
    p = k / n
    d = 1.0 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return max(0.0, c - h), min(1.0, c + h)


def failure_cause(row: dict[str, Any]) -> str | None:
    """Why a run is not a survival: ``fell before/after push``, ``fell``, ``error: Type``, ``lost: reason``."""
    if row["status"] == "failed":
        return "error: " + str(row.get("error") or "").split(":", 1)[0]
    if row["status"] == "lost":
        return "lost: " + str(row.get("error") or "").split(":", 1)[0]
    if row.get("survived"):
        return None
    t_fell, t_push = row.get("sim.t_fell"), row.get("sim.pushes.0.t")
    if t_push is None or t_fell is None:
        return "fell"
    return "fell after push" if t_fell >= t_push else "fell before push"


def summarize_rows(camp: Campaign, rows: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """The campaign summary (``summary.json``, ``--json``)."""
    rows = list(rows)
    ok = [r for r in rows if r["status"] == "ok"]
    surv = sum(1 for r in ok if r["survived"])
    ci = wilson_interval(surv, len(ok))
    causes = Counter(c for c in (failure_cause(r) for r in rows) if c is not None)
    return {"name": camp.name, "digest": camp.digest, "runs": camp.runs, "finished": len(rows),
            "completed": len(ok), "survived": surv,
            "survival_rate": surv / len(ok) if ok else None,
            "survival_rate_ci95": list(ci) if ci else None,
            "failures": dict(sorted(causes.items()))}


def _column_key(c: str) -> tuple[int, str]:
    for i, g in enumerate(_GROUPS):
        if c == g or (g.endswith(".") and c.startswith(g)):
            return i, c
    return len(_GROUPS), c


class ResultsDir:
    """The output folder of one campaign (see the module docstring). Only the client process writes it."""

    def __init__(self, camp: Campaign, out: str | Path, retry_failed: bool = False) -> None:
        self.camp = camp
        self.dir = Path(out)
        self.retry_failed = retry_failed
        self.rows_path = self.dir / "rows.jsonl"
        self.rows: dict[int, dict[str, Any]] = {}
        self._open()

    def _open(self) -> None:
        if self.dir.exists() and not self.dir.is_dir():
            raise UserError(f"--out {self.dir}: exists and is not a folder")
        self.dir.mkdir(parents=True, exist_ok=True)
        meta_path = self.dir / "campaign.json"
        if meta_path.exists():
            try:
                meta = json.loads(meta_path.read_text())
            except (OSError, ValueError):
                raise UserError(f"--out {self.dir}: campaign.json unreadable; not a campaign folder?") from None
            if meta.get("digest") != self.camp.digest:
                raise UserError(f"--out {self.dir}: holds campaign {meta.get('name')!r} of a different file "
                                f"(digest {str(meta.get('digest'))[:12]} != {self.camp.digest[:12]}); "
                                "refusing to mix: use another --out")
        elif self.rows_path.exists():
            raise UserError(f"--out {self.dir}: has rows.jsonl but no campaign.json; refusing to mix")
        else:
            tmp = meta_path.with_suffix(".tmp")
            tmp.write_text(json.dumps({"name": self.camp.name, "digest": self.camp.digest, "file": self.camp.path,
                                       "text": self.camp.text}, indent=1))
            os.replace(tmp, meta_path)
        if self.rows_path.exists():
            with open(self.rows_path) as f:
                text = f.read()
            if text and not text.endswith("\n"):
                # a torn last line (a crash mid-write): end it, so that the next row appended starts a line of its
                # own instead of joining the torn one (which the next resume would then drop with it)
                with open(self.rows_path, "a") as f:
                    f.write("\n")
                    f.flush()
                    os.fsync(f.fileno())
            lines = text.split("\n")
            for ln in lines:
                if not ln.strip():
                    continue
                try:
                    r = json.loads(ln)
                except ValueError:      # a torn line from a crash mid-write: that run is simply not done
                    continue
                if r.get("status") == "lost" or (self.retry_failed and r.get("status") == "failed"):
                    continue            # lost: the engine's failure, not the run's; failed: asked to retry
                i = int(r["run"])
                if i not in self.rows or self.rows[i]["status"] == "failed":   # a retried run's later row wins
                    self.rows[i] = r

    def done(self) -> set[int]:
        """Run indices with a row (``ok`` or ``failed``)."""
        return set(self.rows)

    def add(self, row: dict[str, Any]) -> bool:
        """Append a finished run's row (durably); ``False`` if that run already has one (never a duplicate)."""
        i = int(row["run"])
        if i in self.rows and self.rows[i]["status"] == "ok":
            return False
        line = json.dumps(row, allow_nan=True)
        with open(self.rows_path, "a") as f:
            f.write(line + "\n")
            f.flush()
            os.fsync(f.fileno())
        self.rows[i] = row       # a lost row is in this table and summary; skipped on loading, so a rerun retries it
        return True

    def sorted_rows(self) -> list[dict[str, Any]]:
        return [self.rows[i] for i in sorted(self.rows)]

    def write_table(self) -> Path:
        """``results.parquet`` from the rows so far, sorted by run (atomic replace)."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = self.sorted_rows()
        cols = sorted({c for r in rows for c in r}, key=_column_key)
        table = pa.table({c: pa.array([r.get(c) for r in rows]) for c in cols}) if rows else pa.table({})
        path = self.dir / "results.parquet"
        tmp = path.with_suffix(".parquet.tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, path)
        return path

    def write_summary(self) -> dict[str, Any]:
        s = summarize_rows(self.camp, self.sorted_rows())
        s["out"] = str(self.dir)
        tmp = self.dir / "summary.json.tmp"
        tmp.write_text(json.dumps(s, indent=1))
        os.replace(tmp, self.dir / "summary.json")
        return s


def read_table(out: str | Path):
    """``DIR/results.parquet`` as a pyarrow table (:class:`UserError` if absent)."""
    import pyarrow.parquet as pq

    path = Path(out) / "results.parquet"
    if not path.exists():
        raise UserError(f"{out}: no results.parquet (run bruce campaign run first)")
    return pq.read_table(path)
