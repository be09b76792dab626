"""Segment names: ``/bruce.<namespace>.<segment>`` (namespace = robot name), listing them under /dev/shm."""

from __future__ import annotations

import os
import re

from bruce.config import load_robot
from bruce.shm.errors import ShmError

PREFIX = "bruce"
SHM_DIR = "/dev/shm"
_PART = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


def check_part(kind: str, text: str) -> str:
    """Validate a namespace or segment name: 1-64 of ``[A-Za-z0-9_-]`` (no dots: they separate the parts)."""
    if not isinstance(text, str) or not _PART.match(text):
        raise ShmError(f"bad {kind} name {text!r}: use 1-64 characters of A-Z a-z 0-9 _ -")
    return text


def default_namespace() -> str:
    """The robot name of config/robot.toml (``load_robot().name``)."""
    return load_robot().name


def resolve_namespace(namespace: str | None) -> str:
    return check_part("namespace", default_namespace() if namespace is None else namespace)


def shm_name(namespace: str, segment: str) -> str:
    """The POSIX name ``/bruce.<namespace>.<segment>`` (appears as /dev/shm/bruce.<namespace>.<segment>)."""
    return f"/{PREFIX}.{check_part('namespace', namespace)}.{check_part('segment', segment)}"


def shm_path(namespace: str, segment: str) -> str:
    return SHM_DIR + shm_name(namespace, segment)


def list_segments(namespace: str) -> list[str]:
    """Names of the segments of ``namespace`` present now, sorted (Linux: reads /dev/shm)."""
    head = f"{PREFIX}.{check_part('namespace', namespace)}."
    try:
        entries = os.listdir(SHM_DIR)
    except FileNotFoundError:
        return []
    return sorted(e[len(head):] for e in entries if e.startswith(head) and _PART.match(e[len(head):]))


def list_namespaces() -> list[str]:
    """Every namespace that has at least one segment now, sorted."""
    out = set()
    try:
        entries = os.listdir(SHM_DIR)
    except FileNotFoundError:
        return []
    for e in entries:
        parts = e.split(".")
        if len(parts) == 3 and parts[0] == PREFIX and _PART.match(parts[1]) and _PART.match(parts[2]):
            out.add(parts[1])
    return sorted(out)
