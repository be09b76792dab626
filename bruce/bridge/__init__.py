"""Bridging the blackboard to Zenoh: telemetry out, remote operator commands in (docs/bridge.md).

* :class:`bruce.bridge.bridge.ZenohBridge` -- the process ``bruce bridge zenoh`` runs (reads the blackboard, and
  writes ``user`` only with ``allow_commands``).
* :class:`bruce.bridge.remote.RemoteRobot` -- the receiving side (``bruce shm ls|show|watch --remote``, scripts).
* :class:`bruce.bridge.commands.CommandSender` -- sending ``user`` commands to a bridge.
* :func:`bruce.bridge.record.remote_record` -- record a remote robot to MCAP.
* :mod:`bruce.bridge.wire` -- key expressions and the sample/schema/command formats.

Heavy imports (zenoh) happen inside the functions and classes, not at import of this package.
"""

from __future__ import annotations

from typing import Any

from bruce.bridge.record import remote_record as _rr

__all__ = ["remote_record"]


def remote_record(endpoint: str, path: str, **kwargs: Any) -> dict[str, Any]:
    """Record a remote robot's published segments to MCAP file ``path``.

    Keywords and summary: :func:`bruce.bridge.record.remote_record`."""
    return _rr(endpoint, path, **kwargs)
