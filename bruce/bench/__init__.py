"""Timing benchmarks (``bruce bench <area> --json``), never run by the test suite.

Each module ``bruce/bench/<area>.py`` defines ``run(args) -> dict`` returning ``{case: {"p50_us", "p99_us", "n"}}``
and may define ``add_arguments(parser)``. :mod:`bruce.bench.harness` does the timing and adds the ``machine`` key.
"""
