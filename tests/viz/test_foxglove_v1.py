"""bruce foxglove serves clients of both subprotocols: ``foxglove.websocket.v1`` (the official
``@foxglove/ws-protocol`` client, Lichtblick) and ``foxglove.sdk.v1`` (foxglove-sdk's own), on the same port.

The JavaScript test installs ``@foxglove/ws-protocol`` and ``ws`` from npm into a cache folder once
(``$BRUCE_NPM_CACHE``, default ``~/.cache/bruce-tests/npm``); it is skipped with the reason when node/npm is missing
or the registry cannot be reached.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import pytest

pytest.importorskip("foxglove", reason="foxglove-sdk not installed (pip install -e '.[viz]')")

from bruce.viz.foxglove_client import SUBPROTOCOL, V1_SUBPROTOCOL, FoxgloveClient  # noqa: E402
from bruce.viz.foxglove_stream import rewrite_answer, rewrite_request  # noqa: E402
from tests.viz.test_foxglove import stream  # noqa: E402,F401

JS_CLIENT = Path(__file__).with_name("foxglove_ws_protocol_client.js")
NPM_PACKAGES = ("@foxglove/ws-protocol@0.8.0", "ws@8")


def _state_ticks(c: FoxgloveClient, n: int) -> list[int]:
    c.wait_channels(["/state"], timeout=30)
    c.subscribe(["/state"])
    ticks: list[int] = []
    for _ in range(10 * n):
        m = c.recv(5.0)
        if m is not None and m[0] == "/state":
            ticks.append(json.loads(m[2])["tick"])
            if len(ticks) >= n:
                break
    return ticks


@pytest.mark.parametrize("proto", [V1_SUBPROTOCOL, SUBPROTOCOL])
def test_both_subprotocols_are_served(stream, proto):
    _w, url = stream
    with FoxgloveClient(url, subprotocol=proto) as c:
        assert c.subprotocol == proto
        ticks = _state_ticks(c, 20)
        assert c.server_info is not None and c.server_info["op"] == "serverInfo"
    assert len(ticks) == 20 and ticks == sorted(ticks)


def test_other_subprotocol_is_refused(stream):
    from websockets.exceptions import InvalidHandshake

    _w, url = stream
    with pytest.raises(InvalidHandshake):
        FoxgloveClient(url, subprotocol="not.foxglove", timeout=5.0)


def test_handshake_rewrite_only_for_v1_alone():
    v1 = b"GET / HTTP/1.1\r\nHost: h\r\nsec-websocket-protocol: foxglove.websocket.v1\r\n\r\n"
    head, rewritten = rewrite_request(v1)
    assert rewritten and b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n" in head and b"websocket.v1" not in head
    assert head.startswith(b"GET / HTTP/1.1\r\n") and head.endswith(b"\r\n\r\n")
    both = b"GET / HTTP/1.1\r\nSec-WebSocket-Protocol: foxglove.websocket.v1, foxglove.sdk.v1\r\n\r\n"
    assert rewrite_request(both) == (both, False)
    answer = b"HTTP/1.1 101 Switching Protocols\r\nsec-websocket-protocol: foxglove.sdk.v1\r\n\r\n"
    assert b"Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n" in rewrite_answer(answer)


def _npm_client() -> Path:
    """The folder with node_modules/@foxglove/ws-protocol and ws (installed once); skip if that cannot be."""
    node, npm = shutil.which("node"), shutil.which("npm")
    if node is None or npm is None:
        pytest.skip("node/npm not installed: the official JavaScript client cannot run")
    d = Path(os.environ.get("BRUCE_NPM_CACHE", Path.home() / ".cache" / "bruce-tests" / "npm"))
    if not (d / "node_modules" / "@foxglove" / "ws-protocol").is_dir() or not (d / "node_modules" / "ws").is_dir():
        d.mkdir(parents=True, exist_ok=True)
        try:
            # offline: fail fast (no retries, 20 s per request) and skip, rather than wait on npm's back-off
            r = subprocess.run([npm, "install", "--no-audit", "--no-fund", "--loglevel=error", "--fetch-retries=0",
                                "--fetch-timeout=20000", "--prefix", str(d), *NPM_PACKAGES],
                               capture_output=True, text=True, timeout=120)
        except subprocess.TimeoutExpired:
            pytest.skip("npm install of @foxglove/ws-protocol timed out (offline?)")
        if r.returncode != 0:
            pytest.skip(f"npm install of @foxglove/ws-protocol failed (offline?): {r.stderr.strip()[-200:]}")
    return d


def test_official_js_client_ws_protocol(stream):
    d = _npm_client()
    _w, url = stream
    r = subprocess.run(["node", str(JS_CLIENT), url, "20"], capture_output=True, text=True, timeout=90,
                       env={**os.environ, "NODE_PATH": str(d / "node_modules")})
    out = json.loads(r.stdout.strip().splitlines()[-1])
    assert r.returncode == 0, (out, r.stderr)
    assert out["subprotocol"] == V1_SUBPROTOCOL == out["offered"]
    assert out["serverName"].startswith("bruce ")
    assert {"/state", "/plan", "/joints", "/tf", "/markers"} <= set(out["topics"])
    assert out["schemaEncoding"] == "jsonschema"
    assert len(out["ticks"]) == 20 and out["ticks"] == sorted(out["ticks"])
