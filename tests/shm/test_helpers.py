"""Helpers of the blackboard tests (imported by the other test_shm_* modules), and the tests of the helpers."""

from __future__ import annotations

import os
import subprocess
import sys
import uuid

import numpy as np
import pytest

from bruce.shm.names import SHM_DIR

DEMO_DTYPE = np.dtype([("counter", "i8"), ("x", "f8", (4,))])
DEMO_DTYPE_CODE = 'np.dtype([("counter", "i8"), ("x", "f8", (4,))])'

# hammer record: ~4.8 KB, every field carries the same counter
HAMMER_DTYPE = np.dtype([("counter", "i8"), ("a", "i8", (300,)), ("b", "f8", (300,))])
_N_INT = 301  # counter + a, as int64 words at the start of the record

def new_namespace() -> str:
    return f"t{os.getpid()}_{uuid.uuid4().hex[:8]}"


def leftovers(ns: str) -> list[str]:
    return sorted(e for e in os.listdir(SHM_DIR) if e.startswith(f"bruce.{ns}."))


def remove_all(ns: str) -> None:
    for e in leftovers(ns):
        os.unlink(os.path.join(SHM_DIR, e))


@pytest.fixture
def ns():
    """A fresh namespace; whatever a test leaves in it is removed afterwards (and reported by the test itself)."""
    name = new_namespace()
    yield name
    remove_all(name)


def run_child(code: str, timeout: float = 60) -> subprocess.CompletedProcess:
    """Run Python ``code`` in a fresh interpreter (a real process: its exit is a real exit)."""
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)


def dead_writer(ns: str, name: str, n_writes: int = 3, mid_write: bool = False) -> int:
    """A child creates ``name`` in ``ns`` (DEMO_DTYPE), writes ``n_writes`` records and dies by SIGKILL.

    ``mid_write``: it first leaves the sequence odd, as if killed during a write. Returns its (dead) pid.
    """
    code = f"""
import os, signal, struct, numpy as np
from bruce.shm import Segment
from bruce.shm import layout as L
dt = {DEMO_DTYPE_CODE}
w = Segment.create({name!r}, dt, namespace={ns!r})
rec = np.zeros((), dt)
for i in range({n_writes}):
    rec["counter"] = i + 1
    w.write(rec)
if {mid_write!r}:
    struct.pack_into("<Q", w._mv, L.OFF_SEQ, w.seq() + 1)
print(os.getpid(), flush=True)
os.kill(os.getpid(), signal.SIGKILL)
"""
    p = run_child(code)
    assert p.stdout.strip(), p.stderr
    return int(p.stdout.split()[0])


def fill_hammer(rec: np.ndarray, k: int) -> None:
    """Write counter ``k`` into every field of a HAMMER_DTYPE record."""
    rec["counter"] = k
    rec["a"] = k
    rec["b"] = k


def hammer_consistent(rec, seq: int) -> bool:
    """True if every field of ``rec`` carries the same counter k and the sequence is the one of record k (2 k)."""
    words = np.frombuffer(rec, dtype=np.int64)
    k = int(words[0])
    return seq == 2 * k and bool((words[:_N_INT] == k).all()) and bool((words[_N_INT:].view(np.float64) == k).all())


def test_hammer_check_detects_a_torn_record():
    rec = np.zeros((), HAMMER_DTYPE)
    fill_hammer(rec, 7)
    assert hammer_consistent(rec, 14)
    assert not hammer_consistent(rec, 16)  # sequence of another record
    for field in ("a", "b"):
        for i in (0, -1):
            torn = rec.copy()
            torn[field][i] = 8  # part of one field from the next record
            assert not hammer_consistent(torn, 14), field
    assert not hammer_consistent(rec[()], 16)  # works on the np.void that read() returns too
    assert hammer_consistent(rec[()], 14)


def test_namespace_fixture_cleans_up(ns):
    open(os.path.join(SHM_DIR, f"bruce.{ns}.x"), "wb").close()
    assert leftovers(ns) == ["bruce." + ns + ".x"]
    remove_all(ns)
    assert leftovers(ns) == []
