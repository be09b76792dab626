"""bruce.campaign.results: a campaign's output folder without the engine (resume rules of rows.jsonl, refusing to
mix campaigns, failure causes, the summary and the sorted table).

(The same folder written by the Dask engine, a torn last line and a killed worker: tests/campaign/test_engine.py.)"""

from __future__ import annotations

import json

import pytest

from bruce.campaign.results import ResultsDir, failure_cause, read_table, summarize_rows
from bruce.campaign.spec import parse_campaign
from bruce.errors import UserError

TEXT = """
[campaign]
name = "r"
seed = 1
runs = 4
scenario = "walk"
duration = 1.0
[sample]
push_force = [10.0, 20.0]
push_angle = [0.0, 360.0]
push_time = [0.2, 0.4]
"""


@pytest.fixture(scope="module")
def camp():
    return parse_campaign(TEXT, "results-test.toml")


def _row(i, status="ok", survived=True, **kw):
    return {"run": i, "status": status, "survived": survived, **kw}


def test_resume_keeps_finished_rows_and_retries_lost_ones(camp, tmp_path):
    out = tmp_path / "out"
    d = ResultsDir(camp, out)
    assert d.add(_row(0)) and d.add(_row(1, "failed", None, error="ValueError: x"))
    assert d.add(_row(2, "lost", None, error="KilledWorker: w"))
    assert not d.add(_row(0))                                       # an ok run never gets a second row
    again = ResultsDir(camp, out)
    assert again.done() == {0, 1}                                  # lost: not done, a rerun retries it
    assert ResultsDir(camp, out, retry_failed=True).done() == {0}
    assert again.add(_row(1))                                      # a failed run's retry: its later row wins
    assert ResultsDir(camp, out).rows[1]["status"] == "ok"


def test_a_torn_last_line_is_not_a_finished_run(camp, tmp_path):
    out = tmp_path / "out"
    ResultsDir(camp, out).add(_row(0))
    with open(out / "rows.jsonl", "a") as f:
        f.write('{"run": 3, "status": "o')                         # torn by a crash mid-write
    assert ResultsDir(camp, out).done() == {0}


def test_the_first_row_after_a_torn_line_survives_the_next_resume(camp, tmp_path):
    out = tmp_path / "out"
    ResultsDir(camp, out).add(_row(0))
    with open(out / "rows.jsonl", "a") as f:
        f.write('{"run": 3, "status": "o')
    ResultsDir(camp, out).add(_row(1))
    assert ResultsDir(camp, out).done() == {0, 1}


def test_another_campaign_or_a_stray_folder_is_refused_in_one_line(camp, tmp_path):
    out = tmp_path / "out"
    ResultsDir(camp, out)
    other = parse_campaign(TEXT.replace('name = "r"', 'name = "s"'), "other.toml")
    with pytest.raises(UserError) as e:
        ResultsDir(other, out)
    assert "refusing to mix" in str(e.value) and "'r'" in str(e.value) and "\n" not in str(e.value)
    stray = tmp_path / "stray"
    stray.mkdir()
    (stray / "rows.jsonl").write_text("")
    with pytest.raises(UserError, match="has rows.jsonl but no campaign.json"):
        ResultsDir(camp, stray)
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(UserError, match="exists and is not a folder"):
        ResultsDir(camp, f)
    meta = json.loads((out / "campaign.json").read_text())
    assert meta["digest"] == camp.digest and meta["text"] == camp.text


@pytest.mark.parametrize("row,cause", [
    (_row(0), None),
    (_row(0, survived=False), "fell"),
    (_row(0, survived=False, **{"sim.t_fell": 1.0, "sim.pushes.0.t": 1.5}), "fell before push"),
    (_row(0, survived=False, **{"sim.t_fell": 1.5, "sim.pushes.0.t": 1.5}), "fell after push"),
    (_row(0, "failed", None, error="ConfigError: bad key"), "error: ConfigError"),
    (_row(0, "lost", None, error="KilledWorker: gone"), "lost: KilledWorker"),
])
def test_failure_causes(row, cause):
    assert failure_cause(row) == cause


def test_summary_counts_only_completed_runs_in_the_rate(camp):
    rows = [_row(0), _row(1, survived=False), _row(2), _row(3, "failed", None, error="E: x")]
    s = summarize_rows(camp, rows)
    assert (s["runs"], s["finished"], s["completed"], s["survived"]) == (4, 4, 3, 2)
    assert s["survival_rate"] == pytest.approx(2 / 3)
    lo, hi = s["survival_rate_ci95"]
    assert lo < 2 / 3 < hi
    assert s["failures"] == {"error: E": 1, "fell": 1}
    empty = summarize_rows(camp, [])
    assert empty["survival_rate"] is None and empty["survival_rate_ci95"] is None


def test_table_is_sorted_by_run_with_grouped_columns_and_summary_written(camp, tmp_path):
    out = tmp_path / "out"
    d = ResultsDir(camp, out)
    for i in (2, 0, 1):
        d.add(_row(i, **{"sim.t_fell": None, "in.push_force": 10.0 + i, "seed": 100 + i, "zz_extra": i}))
    d.write_table()
    t = read_table(out)
    assert t.column("run").to_pylist() == [0, 1, 2]
    assert t.column_names[:3] == ["run", "seed", "status"] and t.column_names[-1] == "zz_extra"
    assert t.column_names.index("in.push_force") < t.column_names.index("sim.t_fell")
    s = d.write_summary()
    assert json.loads((out / "summary.json").read_text()) == s and s["out"] == str(out)
    with pytest.raises(UserError, match="no results.parquet"):
        read_table(tmp_path / "none")
