"""A minimal Foxglove WebSocket protocol client (subprotocol ``foxglove.sdk.v1``, the successor of
``foxglove.websocket.v1`` with the same framing, or ``foxglove.websocket.v1`` itself), for tests and
``bruce bench view``.

Protocol (https://github.com/foxglove/ws-protocol): text frames are JSON operations (``serverInfo``, ``advertise``
with ``channels`` [{id, topic, encoding, schemaName, schema, schemaEncoding}], ``subscribe``); binary frames start
with an opcode byte; opcode 1 (message data) is ``u32 subscription id, u64 receive time ns, payload`` (little
endian).
"""

from __future__ import annotations

import json
import struct
import time
from typing import Any

SUBPROTOCOL = "foxglove.sdk.v1"  # the SDK server (0.30) accepts this one; older servers spoke "foxglove.websocket.v1"
V1_SUBPROTOCOL = "foxglove.websocket.v1"  # what @foxglove/ws-protocol and Lichtblick offer (bruce foxglove serves both)


class FoxgloveClient:
    """Connect, collect advertised channels, subscribe to topics, and receive messages."""

    def __init__(self, url: str, timeout: float = 10.0, subprotocol: str = SUBPROTOCOL):
        from websockets.sync.client import connect

        self.ws = connect(url, subprotocols=[subprotocol], open_timeout=timeout, max_size=2**26)  # type: ignore[list-item]
        self.subprotocol = self.ws.subprotocol  # what the server accepted
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[int, dict[str, Any]] = {}
        self._sub_topic: dict[int, str] = {}
        self._next_sub = 1

    def _handle_text(self, msg: dict[str, Any]) -> None:
        op = msg.get("op")
        if op == "serverInfo":
            self.server_info = msg
        elif op == "advertise":
            for ch in msg["channels"]:
                self.channels[int(ch["id"])] = ch
        elif op == "unadvertise":
            for cid in msg["channelIds"]:
                self.channels.pop(int(cid), None)

    def recv(self, timeout: float) -> tuple[str, int, bytes] | None:
        """Next message-data frame as ``(topic, receive_time_ns, payload)``; handles text frames on the way.
        None if nothing arrived within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                return None
            try:
                frame = self.ws.recv(timeout=left)
            except TimeoutError:
                return None
            if isinstance(frame, str):
                self._handle_text(json.loads(frame))
                continue
            if frame and frame[0] == 1:
                sub, t = struct.unpack_from("<IQ", frame, 1)
                return self._sub_topic.get(sub, "?"), t, bytes(frame[13:])

    def wait_channels(self, topics: list[str], timeout: float = 10.0) -> dict[str, dict[str, Any]]:
        """Block until every topic in ``topics`` is advertised; ``{topic: channel}``."""
        deadline = time.monotonic() + timeout
        while True:
            by_topic = {c["topic"]: c for c in self.channels.values()}
            if all(t in by_topic for t in topics):
                return by_topic
            if time.monotonic() > deadline:
                raise TimeoutError(f"not advertised within {timeout:g} s: "
                                   f"{sorted(set(topics) - set(by_topic))} (have {sorted(by_topic)})")
            self.recv(0.1)

    def subscribe(self, topics: list[str]) -> None:
        by_topic = {c["topic"]: c for c in self.channels.values()}
        subs = []
        for t in topics:
            sid = self._next_sub
            self._next_sub += 1
            self._sub_topic[sid] = t
            subs.append({"id": sid, "channelId": by_topic[t]["id"]})
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def close(self) -> None:
        self.ws.close()

    def __enter__(self) -> "FoxgloveClient":
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
