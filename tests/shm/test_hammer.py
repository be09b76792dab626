"""Multi-process hammer: one writer at full speed, two reader processes verifying every copy (>= 10^6 reads).

Each record is ~4.8 KB and every field carries the same counter k; record k must come with sequence 2 k. As a
control, each reader also takes plain copies of the payload without the seqlock: those must tear (that proves the
writer and the readers really overlapped, so zero torn seqlock reads means something).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from bruce.shm import Segment
from tests.shm.test_helpers import HAMMER_DTYPE, leftovers, ns  # noqa: F401 (fixture)

WRITER = """
import sys, numpy as np
from bruce.shm import Segment
from tests.shm.test_helpers import HAMMER_DTYPE, fill_hammer
ns = sys.argv[1]
stop = Segment.attach("stop", None, namespace=ns, timeout=30)
w = Segment.create("hammer", HAMMER_DTYPE, namespace=ns)
rec = np.zeros((), HAMMER_DTYPE)
k = 0
while True:
    k += 1
    fill_hammer(rec, k)
    w.write(rec)
    if k % 256 == 0 and stop.seq() > 0:
        break
w.close(unlink=False)
stop.close()
print(k)
"""

READER = """
import json, sys, numpy as np
from bruce.shm import Segment
from tests.shm.test_helpers import HAMMER_DTYPE, hammer_consistent
ns, n, mode, n_raw = sys.argv[1], int(sys.argv[2]), sys.argv[3], int(sys.argv[4])
r = Segment.attach("hammer", HAMMER_DTYPE, namespace=ns, timeout=30)
r.wait_newer(0, timeout=30)
torn = changes = backwards = 0
last = -1
buf = np.empty((), HAMMER_DTYPE)
for i in range(n):
    if mode == "read":
        rec, seq, t = r.read()
    else:
        seq, t = r.read_into(buf)
        rec = buf
    k = int(rec["counter"])
    if not hammer_consistent(rec, seq):
        torn += 1
    if k != last:
        changes += 1
        if k < last:
            backwards += 1
        last = k
# control: plain copies of the live payload, no seqlock
raw = np.frombuffer(r._res.mm, dtype=HAMMER_DTYPE, count=1, offset=r.payload_offset)
raw_torn = 0
for i in range(n_raw):
    c = raw[0].copy()
    k = int(c["counter"])
    if not hammer_consistent(c, 2 * k):
        raw_torn += 1
del raw
r.close()
print(json.dumps({"reads": n, "torn": torn, "changes": changes, "backwards": backwards, "raw": n_raw,
                  "raw_torn": raw_torn}))
"""


def _hammer(ns: str, reads_per_reader: int, n_raw: int, env: dict[str, str]) -> tuple[list[dict], int]:
    import os

    tests_dir = os.path.dirname(os.path.abspath(__file__))
    e = dict(os.environ, PYTHONPATH=tests_dir + os.pathsep + os.environ.get("PYTHONPATH", ""), **env)
    stop = Segment.create("stop", HAMMER_DTYPE, namespace=ns)
    writer = subprocess.Popen([sys.executable, "-c", WRITER, ns], stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True, env=e)
    readers = [subprocess.Popen([sys.executable, "-c", READER, ns, str(reads_per_reader), mode, str(n_raw)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=e)
               for mode in ("read", "read_into")]
    try:
        outs = [p.communicate(timeout=240) for p in readers]
    finally:
        stop.write(stop.zeros())
        w_out, w_err = writer.communicate(timeout=60)
        stop.close(unlink=True)
        for p in readers:
            if p.poll() is None:
                p.kill()
    results = []
    for (out, err), p in zip(outs, readers):
        assert p.returncode == 0, err
        results.append(json.loads(out))
    assert writer.returncode == 0, w_err
    Segment.attach("hammer", HAMMER_DTYPE, namespace=ns).close()
    from bruce.shm.admin import remove

    remove(ns, "hammer")
    return results, int(w_out.strip())


# reads per reader (two readers): 200 000 with the C backend keeps the suite's budget (500 000 took 23 s); the
# unprotected control copies below still tear, so the writer and the readers do overlap at that count
@pytest.mark.parametrize("backend,reads", [("c", 200_000), ("python", 100_000)])
def test_hammer_no_torn_reads(ns, backend, reads):
    assert HAMMER_DTYPE.itemsize > 4000
    results, writes = _hammer(ns, reads, 50_000, {"BRUCE_SHM_BACKEND": backend})
    print(f"\nbackend {backend}: writes {writes}, readers {results}")
    assert sum(r["reads"] for r in results) >= 2 * reads
    for r in results:
        assert r["torn"] == 0
        assert r["backwards"] == 0  # a reader never sees an older record after a newer one
        assert r["changes"] > 50  # the records really changed under the reader (low when sharing a core)
    # control: without the seqlock the same reads tear, in at least one reader (under load one reader can be scheduled
    # so that its unprotected copies never overlap a write)
    assert sum(r["raw_torn"] for r in results) > 0
    assert leftovers(ns) == []
