"""``bruce foxglove`` from the command line: --json gives its result as one object (a real foxglove-sdk server)."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("foxglove")


def test_foxglove_json_counts_what_it_forwarded(cli):
    r = cli("foxglove", "--port", "0", "--duration", "0.3", "--json", "--robot", "nostack_json_fox", timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["url"].startswith("ws://127.0.0.1:") and out["robot"] == "nostack_json_fox"
    assert out["seconds"] >= 0.3 and set(out["records"]) >= {"state", "plan"}
    assert all(n == 0 for n in out["records"].values())          # no stack in that namespace: nothing to forward
    assert "bruce foxglove: ws://" in r.stderr
