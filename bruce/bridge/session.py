"""Opening a Zenoh session for the bridge or a remote tool: explicit endpoints, loopback by default, no multicast.

Endpoints are Zenoh locators (``tcp/192.168.1.20:7447``, ``udp/...``, ``tcp/[::1]:7447``); ``HOST:PORT`` alone
means TCP. Multicast scouting is always off: a bridge is only reachable where it listens, and a laptop connects to
it (or both connect to a ``zenohd`` router) explicitly.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from typing import Any

from bruce.errors import UserError

DEFAULT_PORT = 7447
DEFAULT_LISTEN = f"tcp/127.0.0.1:{DEFAULT_PORT}"  # loopback only unless an endpoint is given
_PROTO = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/.+")
_HOSTPORT = re.compile(r"^(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})$")


def normalize_endpoint(text: str) -> str:
    """A Zenoh locator from ``proto/host:port`` or ``host:port`` (TCP); UserError otherwise."""
    t = str(text).strip()
    if _PROTO.match(t):
        return t
    m = _HOSTPORT.match(t)
    if m and 0 < int(m.group(2)) < 65536:
        return f"tcp/{t}"
    raise UserError(f"bad Zenoh endpoint {text!r}: expected PROTO/HOST:PORT (e.g. tcp/192.168.1.20:7447) or "
                    "HOST:PORT")


@dataclass(frozen=True)
class SessionSpec:
    """How to open a session. ``mode``: ``peer`` or ``client`` (client needs ``connect``)."""

    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)  # further Zenoh config keys (JSON values), e.g. for tests

    def config(self) -> Any:
        """The ``zenoh.Config``."""
        import zenoh

        if self.mode not in ("peer", "client"):
            raise UserError(f"--mode must be peer or client, got {self.mode!r}")
        if self.mode == "client" and not self.connect:
            raise UserError("client mode needs --connect ENDPOINT (a zenohd router or a peer)")
        if self.mode == "client" and self.listen:
            raise UserError("client mode does not listen: drop --listen or use --mode peer")
        c = zenoh.Config()
        c.insert_json5("mode", json.dumps(self.mode))
        c.insert_json5("scouting/multicast/enabled", "false")
        c.insert_json5("connect/endpoints", json.dumps([normalize_endpoint(e) for e in self.connect]))
        if self.mode == "peer":
            c.insert_json5("listen/endpoints", json.dumps([normalize_endpoint(e) for e in self.listen]))
        for k, v in self.extra.items():
            c.insert_json5(k, json.dumps(v))
        return c


def bridge_spec(mode: str = "peer", listen: list[str] | None = None, connect: list[str] | None = None) -> SessionSpec:
    """The bridge's session: listens on ``listen`` (default: loopback :7447 in peer mode, none with ``connect``)."""
    lis = tuple(listen or ())
    con = tuple(connect or ())
    if mode == "peer" and not lis and not con:
        lis = (DEFAULT_LISTEN,)
    return SessionSpec(mode, lis, con)


def remote_spec(endpoint: str, timeout: float = 3.0) -> SessionSpec:
    """A remote tool's session: a peer that connects to ``endpoint`` (failing after ``timeout`` s if it cannot)
    and listens nowhere."""
    return SessionSpec("peer", (), (normalize_endpoint(endpoint),),
                       {"connect/exit_on_failure": True, "connect/timeout_ms": int(timeout * 1000)})


def open_session(spec: SessionSpec) -> Any:
    """``zenoh.open`` with a one-line UserError on failure (endpoint in use, unreachable, bad locator)."""
    import zenoh

    try:
        return zenoh.open(spec.config())
    except zenoh.ZError as e:
        where = ", ".join([*(f"listen {x}" for x in spec.listen), *(f"connect {x}" for x in spec.connect)])
        msg = re.sub(r" at /\S+:\d+\.?", "", str(e).splitlines()[0] if str(e) else repr(e))
        raise UserError(f"cannot open the Zenoh session ({where}): {msg}") from None


def callback(fn: Any) -> Any:
    """A Zenoh callback handler running ``fn`` directly in Zenoh's receiving thread.

    zenoh-python's default for a plain callable runs it in an extra, non-daemon Python thread, which keeps the
    interpreter from exiting while the declaration lives (a forgotten ``close()`` hangs the process) and adds a
    thread hop per sample. ``fn`` must therefore be short and must not block.
    """
    import zenoh

    try:
        return zenoh.handlers.Callback(fn, indirect=False)
    except TypeError:  # a 1.x without the (unstable) keyword: the default handler
        return fn
