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


def load_config_file(path: str) -> Any:
    """A ``zenoh.Config`` from a standard Zenoh JSON5 configuration file; UserError (one line) if unreadable."""
    import zenoh

    try:
        return zenoh.Config.from_file(str(path))
    except (zenoh.ZError, OSError, ValueError) as e:
        first = re.sub(r" at /\S+:\d+\.?", "", str(e).splitlines()[0] if str(e) else repr(e))
        raise UserError(f"--zenoh-config {path}: {first}") from None


def _get(cfg: Any, key: str) -> Any:
    """A value of a zenoh.Config as plain JSON (None if unset or unknown)."""
    try:
        return json.loads(cfg.get_json(key))
    except Exception:  # noqa: BLE001 - zenoh raises its own error for unknown keys
        return None


def _endpoints(cfg: Any, key: str, mode: str) -> list[str]:
    """``listen/endpoints`` or ``connect/endpoints`` a config file set: a list, or per mode ``{peer: [...]}``.
    Zenoh fills keys a file leaves out with its defaults (listen on every interface, any port): a value equal to
    the default is taken as not set, so that only endpoints named somewhere are opened."""
    import zenoh

    v = _get(cfg, key)
    if v == _get(zenoh.Config(), key):
        return []
    if isinstance(v, dict):
        v = v.get(mode)
    return [str(e) for e in v] if isinstance(v, list) else []


@dataclass(frozen=True)
class SessionSpec:
    """How to open a session. ``mode``: ``peer`` or ``client`` (client needs ``connect``).

    ``config_file``: a standard Zenoh JSON5 config (TLS, user/password authentication, access control, ...); its
    listen/connect endpoints are kept and ``listen``/``connect`` are added to them; ``mode`` and multicast
    scouting (always off) override it."""

    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    extra: dict[str, Any] = field(default_factory=dict)  # further Zenoh config keys (JSON values), e.g. for tests
    config_file: str | None = None

    def base(self) -> Any:
        """The config file's ``zenoh.Config`` (a default one without a file)."""
        import zenoh

        return zenoh.Config() if self.config_file is None else load_config_file(self.config_file)

    def endpoints(self, base: Any = None) -> tuple[list[str], list[str]]:
        """``(listen, connect)`` locators in effect: the file's, then ours (the default listen endpoint when there
        is none at all in peer mode)."""
        b = self.base() if base is None else base
        lis = [*_endpoints(b, "listen/endpoints", self.mode), *(normalize_endpoint(e) for e in self.listen)]
        con = [*_endpoints(b, "connect/endpoints", self.mode), *(normalize_endpoint(e) for e in self.connect)]
        if self.mode == "peer" and self.default_listen and not lis and not con:
            lis = [DEFAULT_LISTEN]
        return lis, con

    default_listen: bool = False  # bridge: listen on DEFAULT_LISTEN when neither the file nor we name an endpoint

    def config(self) -> Any:
        """The ``zenoh.Config``."""
        if self.mode not in ("peer", "client"):
            raise UserError(f"--mode must be peer or client, got {self.mode!r}")
        c = self.base()
        lis, con = self.endpoints(c)
        if self.mode == "client" and not con:
            raise UserError("client mode needs --connect ENDPOINT (a zenohd router or a peer)")
        if self.mode == "client" and self.listen:
            raise UserError("client mode does not listen: drop --listen or use --mode peer")
        c.insert_json5("mode", json.dumps(self.mode))
        c.insert_json5("scouting/multicast/enabled", "false")
        c.insert_json5("connect/endpoints", json.dumps(con))
        if self.mode == "peer":
            c.insert_json5("listen/endpoints", json.dumps(lis))
        if self.config_file is None:
            # Zenoh 1.x enables its shared-memory transport by default: a 16 MB pool in /dev/shm per session that
            # sends a large sample, which a crashed session or a reader that outlived it leaves behind
            # (eclipse-zenoh/zenoh#2787; 16 MB of *.zenoh files per test-suite run here). The bridge's peers are on
            # other machines, and on the robot the blackboard is the shared memory: off unless a config file says
            c.insert_json5("transport/shared_memory/enabled", "false")
        for k, v in self.extra.items():
            c.insert_json5(k, json.dumps(v))
        return c

    def describe(self) -> str:
        lis, con = self.endpoints()
        return ", ".join([*(f"listening {e}" for e in lis), *(f"connecting {e}" for e in con)])


_LOOPBACK = re.compile(r"^(127\.\d+\.\d+\.\d+|\[::1\]|localhost)$")


def is_loopback(locator: str) -> bool:
    """Whether a Zenoh locator only reaches this machine (127.0.0.0/8, [::1], localhost, a unix socket)."""
    proto, _, rest = str(locator).partition("/")
    if proto.startswith("unixsock"):
        return True
    host = rest.split("#")[0].split("?")[0].rpartition(":")[0]
    return bool(_LOOPBACK.match(host))


def authentication_gaps(spec: SessionSpec) -> list[str]:
    """The non-loopback endpoints of ``spec`` that Zenoh does not authenticate (empty: every one is).

    A listen endpoint is authenticated with a user/password dictionary (``transport/auth/usrpwd/dictionary_file``:
    peers without valid credentials are refused) or, for ``tls/``/``quic/``, with mutual TLS
    (``transport/link/tls/enable_mtls`` and a ``root_ca_certificate``: peers without a certificate of that CA are
    refused). A connect endpoint (a router) is authenticated with our user/password or mutual TLS; that router must
    then apply access control to whoever it forwards commands from (docs/bridge.md)."""
    base = spec.base()
    lis, con = spec.endpoints(base)
    pw = _get(base, "transport/auth/usrpwd") or {}
    tls = _get(base, "transport/link/tls") or {}
    mtls = bool(tls.get("enable_mtls")) and bool(tls.get("root_ca_certificate"))
    gaps = []
    for kind, eps, pw_ok in (("listen", lis, bool(pw.get("dictionary_file"))),
                             ("connect", con, bool(pw.get("user")) and bool(pw.get("password")))):
        for e in eps:
            if is_loopback(e):
                continue
            if pw_ok or (mtls and e.split("/")[0] in ("tls", "quic")):
                continue
            gaps.append(f"{kind} {e}")
    return gaps


def bridge_spec(mode: str | None = "peer", listen: list[str] | None = None, connect: list[str] | None = None,
                config_file: str | None = None) -> SessionSpec:
    """The bridge's session: listens on ``listen`` (default: loopback :7447 in peer mode when neither the config
    file nor ``connect`` names an endpoint). ``mode`` None: the config file's ``mode`` (Zenoh's default: peer)."""
    if mode is None:
        mode = "peer"
        if config_file is not None:
            m = _get(load_config_file(config_file), "mode")
            mode = m if isinstance(m, str) else "peer"
    return SessionSpec(mode, tuple(listen or ()), tuple(connect or ()), config_file=config_file,
                       default_listen=True)


def remote_spec(endpoint: str, timeout: float = 3.0, config_file: str | None = None) -> SessionSpec:
    """A remote tool's session: a peer that connects to ``endpoint`` (failing after ``timeout`` s if it cannot)
    and listens nowhere. ``config_file``: a Zenoh JSON5 config with our credentials (user/password, client
    certificate) for a bridge that authenticates."""
    return SessionSpec("peer", (), (normalize_endpoint(endpoint),),
                       {"connect/exit_on_failure": True, "connect/timeout_ms": int(timeout * 1000),
                        "listen/endpoints": []}, config_file=config_file)


def open_session(spec: SessionSpec) -> Any:
    """``zenoh.open`` with a one-line UserError on failure (endpoint in use, unreachable, bad locator)."""
    import zenoh

    try:
        return zenoh.open(spec.config())
    except zenoh.ZError as e:
        try:
            where = spec.describe()
        except UserError:
            where = ""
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
