"""The vocabulary of the stack, defined once, below every layer: the blackboard's schemas, the controllers and the
tools all take their enums and ids from here.

Gait ids are the ``gait`` byte of the ``user`` and ``plan`` segments: 0 = the gait the stack was started with, then
:data:`GAIT_NAMES` in order (the gait sets ``[bruce.<name>]`` of ``config/gait.toml``).
"""

from __future__ import annotations

from enum import IntEnum

from bruce.errors import ConfigError

GAIT_NAMES = ("walk", "run", "hop1", "hop2", "dance")
"""Gait set names under ``[bruce.*]``; the id of ``GAIT_NAMES[k]`` is ``k + 1`` (0 = the launch default)."""

Gait = IntEnum("Gait", [("DEFAULT", 0)] + [(n.upper(), k + 1) for k, n in enumerate(GAIT_NAMES)])
"""Gait ids as an enum (``Gait.RUN == gait_id("run")``; ``DEFAULT`` = the launch gait): the ``gait`` field of the
``user`` segment takes these names, e.g. ``bruce shm set user gait=run``."""


def gait_id(name: str) -> int:
    """The id of a gait name (``"bruce."`` prefix allowed); 0 for an empty name."""
    n = name.removeprefix("bruce.")
    if not n:
        return 0
    if n not in GAIT_NAMES:
        raise ConfigError(f"unknown gait {name!r} (known: {', '.join(GAIT_NAMES)})")
    return GAIT_NAMES.index(n) + 1


def gait_name(gid: int) -> str:
    """Inverse of :func:`gait_id` (``""`` for 0 or an unknown id)."""
    return GAIT_NAMES[gid - 1] if 1 <= gid <= len(GAIT_NAMES) else ""
