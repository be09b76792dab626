"""``bruce view`` from the command line: --json gives its result as one object (a real viser server, no stack)."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("viser")


def test_view_json_says_what_it_served(cli):
    r = cli("view", "--port", "0", "--duration", "0.3", "--json", "--robot", "nostack_json_view", timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["url"].startswith("http://127.0.0.1:") and not out["url"].endswith(":0/")
    assert out["source"] == "robot 'nostack_json_view'" and out["seconds"] >= 0.3 and out["clients_at_end"] == 0
    assert "bruce view: http://" in r.stderr                      # the human line moved to stderr
