"""Campaigns on real Dask clusters: same table on 1 and 2 workers, a worker killed mid-campaign, a dask scheduler and
worker started as subprocesses, resume, failed runs as rows.

Runs are 0.25 s scenarios with a push at 0.05-0.15 s (the engine is under test, not the robot); the clusters are
shared by the tests of this module (starting worker processes is most of the cost on a loaded machine).
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from bruce.campaign.engine import open_client, run_campaign  # noqa: E402
from bruce.campaign.results import read_table  # noqa: E402
from bruce.campaign.spec import parse_campaign  # noqa: E402
from bruce.errors import UserError  # noqa: E402

RUNS = 20
CAMPAIGN = f"""
[campaign]
name = "engine-test"
seed = 11
runs = {RUNS}
scenario = "walk"
duration = 0.25
[sample]
push_force = [5.0, 80.0]
push_angle = [0.0, 360.0]
push_time = [0.05, 0.15]
push_duration = [0.05, 0.1]
[grid]
vx = [0.0, 0.3]
"""
MACHINE_COLUMNS = ("wall_s", "worker")
KILL_RUNS = 10
"""The kill test's campaign: the first runs of the same file (``runs`` is not hashed: the same rows)."""
HANG_GUARD_S = 300.0


def table_rows(out: Path) -> list[str]:
    """The results table without the columns that depend on the machine (wall time, worker), one JSON text per row
    (so that NaN compares equal to NaN: the comparison is of the bits written, not of float equality)."""
    return [json.dumps({k: v for k, v in r.items() if k not in MACHINE_COLUMNS}, sort_keys=True)
            for r in read_table(out).to_pylist()]


def jsonl_runs(out: Path) -> list[int]:
    return [json.loads(ln)["run"] for ln in (out / "rows.jsonl").read_text().splitlines() if ln.strip()]


def jsonl_runs_tolerant(out: Path) -> list[int]:
    """Run indices of rows.jsonl, skipping a torn line."""
    runs = []
    for ln in (out / "rows.jsonl").read_text().splitlines():
        try:
            runs.append(json.loads(ln)["run"])
        except ValueError:
            pass
    return runs


@pytest.fixture(scope="module")
def camp():
    return parse_campaign(CAMPAIGN, "engine-test.toml")


@pytest.fixture(scope="module")
def client1():
    with open_client(workers=1) as c:
        yield c


@pytest.fixture(scope="module")
def client2():
    with open_client(workers=2) as c:
        yield c


@pytest.fixture(scope="module")
def one_worker(camp, client1, tmp_path_factory):
    out = tmp_path_factory.mktemp("one") / "out"
    s = run_campaign(camp, str(out), client1)
    assert s["finished"] == RUNS and s["completed"] == RUNS
    return out


def test_two_workers_give_the_same_table_as_one(camp, client2, one_worker, tmp_path):
    rows1 = table_rows(one_worker)
    raw = read_table(one_worker).to_pylist()
    assert [r["run"] for r in raw] == list(range(RUNS))
    assert all(r["status"] == "ok" for r in raw)
    assert len({r["in.push_force"] for r in raw}) == RUNS
    out = tmp_path / "two"
    s = run_campaign(camp, str(out), client2)
    assert table_rows(out) == rows1
    assert len({r["worker"] for r in read_table(out).to_pylist()}) == 2
    summary = json.loads((out / "summary.json").read_text())
    assert summary["runs"] == RUNS and summary["survived"] == s["survived"]
    lo, hi = summary["survival_rate_ci95"]
    assert lo <= summary["survival_rate"] <= hi
    assert sum(summary["failures"].values()) == RUNS - summary["survived"]


def test_worker_killed_mid_campaign_leaves_no_missing_or_duplicate_row(camp, client2, one_worker, tmp_path):
    out = tmp_path / "killed"
    killed: list[int] = []
    pids = client2.run(os.getpid)

    def kill_busy_worker(row: dict) -> None:
        if killed or len(jsonl_runs(out)) < 2:
            return
        busy = [w for w, keys in client2.processing().items() if keys and w in pids]
        if not busy:        # between two runs: kill at the next row instead
            return
        pid = pids[busy[0]]
        os.kill(pid, signal.SIGKILL)    # the nanny restarts it; its running task is rescheduled
        killed.append(pid)

    run_campaign(replace(camp, runs=KILL_RUNS), str(out), client2, on_row=kill_busy_worker)
    assert killed
    assert sorted(jsonl_runs(out)) == list(range(KILL_RUNS))     # every run exactly once, even in the raw rows
    assert table_rows(out) == table_rows(one_worker)[:KILL_RUNS]


def test_resume_skips_finished_rows(camp, client1, one_worker, tmp_path):
    out = tmp_path / "resume"
    shutil.copytree(one_worker, out)
    lines = (out / "rows.jsonl").read_text().splitlines()
    # 16 runs done, then a crash mid-write of the 17th row
    (out / "rows.jsonl").write_text("\n".join(lines[:16]) + "\n" + lines[16][: len(lines[16]) // 2])
    done_before = set(jsonl_runs_tolerant(out))
    new: list[int] = []
    run_campaign(camp, str(out), client1, on_row=lambda r: new.append(r["run"]))
    assert len(new) == RUNS - 16 and not set(new) & done_before
    assert table_rows(out) == table_rows(one_worker)
    # the same folder with a changed file refuses to mix (one-line UserError)
    with pytest.raises(UserError, match="refusing to mix"):
        run_campaign(parse_campaign(CAMPAIGN.replace("seed = 11", "seed = 12")), str(out), client1)


def test_a_run_that_raises_is_a_failed_row(camp, client1, one_worker, tmp_path):
    # the same digest with a broken installation (as if a configuration file were wrong): every run raises
    broken = replace(camp, runs=3, fixed={**camp.fixed, "scenario": "no-such-scenario"})
    s = run_campaign(broken, str(tmp_path / "f"), client1)
    rows = read_table(tmp_path / "f").to_pylist()
    assert [r["status"] for r in rows] == ["failed"] * 3
    assert all("no-such-scenario" in r["error"] for r in rows)
    assert s["finished"] == 3 and s["completed"] == 0 and s["failures"] == {"error: UserError": 3}
    fixed = replace(camp, runs=3)
    new: list[int] = []
    run_campaign(fixed, str(tmp_path / "f"), client1, on_row=lambda r: new.append(r["run"]))
    assert new == []                                   # failed rows are kept by a plain rerun
    run_campaign(fixed, str(tmp_path / "f"), client1, on_row=lambda r: new.append(r["run"]), retry_failed=True)
    assert sorted(new) == [0, 1, 2]
    assert table_rows(tmp_path / "f") == table_rows(one_worker)[:3]
    assert len(jsonl_runs(tmp_path / "f")) == 6        # the failed rows stay in the log, the later ones count


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_scheduler_and_worker_subprocesses(camp, one_worker, tmp_path):
    port = free_port()
    addr = f"tcp://127.0.0.1:{port}"
    dask = shutil.which("dask") or pytest.skip("no dask command")
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)]
    try:
        procs.append(subprocess.Popen([dask, "worker", addr, "--nthreads", "1", "--nworkers", "1",
                                       "--no-dashboard", "--name", "loopback-worker"],
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env))
        f = tmp_path / "c.toml"
        f.write_text(CAMPAIGN.replace(f"runs = {RUNS}", "runs = 4"))   # the same runs 0-3 (runs is not hashed)
        out = tmp_path / "sched"
        r = subprocess.run([sys.executable, "-m", "bruce.cli.main", "campaign", "run", str(f), "--out", str(out),
                            "--scheduler", addr, "--json"], capture_output=True, text=True, timeout=HANG_GUARD_S,
                           env=env)
        assert r.returncode == 0, r.stderr
        s = json.loads(r.stdout)
        assert s["finished"] == 4
        rows = read_table(out).to_pylist()
        assert {row["worker"] for row in rows} == {"loopback-worker"}
        assert table_rows(out) == table_rows(one_worker)[:4]
    finally:
        for p in reversed(procs):
            p.terminate()
        deadline = time.monotonic() + 30.0
        for p in procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()


def test_loops_on_the_cluster(client1):
    """The other loops' ``map_fn`` is the engine's: the design optimizer's objects travel to a real worker."""
    from bruce.analysis import biped5 as B
    from bruce.campaign.engine import client_map

    serial = B.optimize("ma", "xy", "2", 1, levels=2, de_maxiter=1, progress=None)
    mapped = B.optimize("ma", "xy", "2", 1, levels=2, de_maxiter=1, progress=None, map_fn=client_map(client1))
    assert mapped.stage_best["grid"] == serial.stage_best["grid"] and mapped.objective >= mapped.stage_best["grid"]
