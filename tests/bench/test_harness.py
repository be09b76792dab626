"""bruce.bench.harness: the side-by-side timing helper (what it calls and reports, never how fast)."""

from __future__ import annotations

from bruce.bench.harness import time_pair


def test_time_pair_runs_both_on_the_same_inputs():
    seen_a: list[int] = []
    seen_b: list[int] = []
    cur = {"i": -1}

    def setup(i: int) -> None:
        cur["i"] = i

    a, b, ratio = time_pair(lambda: seen_a.append(cur["i"]), lambda: seen_b.append(cur["i"]), n=50, warmup=5,
                            setup=setup)
    assert seen_a == seen_b == list(range(5)) + list(range(50))
    for r in (a, b):
        assert r["n"] == 50 and set(r) >= {"p50_us", "p99_us", "cpu_p50_us", "cpu_p99_us"}
        assert 0.0 <= r["p50_us"] <= r["p99_us"]
    assert set(ratio) == {"p50", "p99", "cpu_p50", "cpu_p99"} and (ratio["p50"] is None or ratio["p50"] > 0.0)
