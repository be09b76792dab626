"""Issue #20 measurement: file size and recorder CPU per 500 Hz `state` segment, per recording encoding.

Run: nice -n 5 python docs/dev/issue-20-recording-measure.py [SHORT_S LONG_S REPEATS]

A writer process writes `state` at 500 Hz (a random walk, so zstd sees realistic data); a recorder process
(`python -m bruce.shm.record --segments state --priority normal --encoding E --duration D`) records it. CPU is
the recorder's user+system time (os.wait4); the marginal cost per second of recording is
(cpu(LONG) - cpu(SHORT)) / (LONG - SHORT), which removes start-up (imports) and shut-down. File size per second
likewise. Encodings are interleaved in each repeat (the machine is shared: compare within a repeat).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

WRITER = r"""
import sys, time, numpy as np
from bruce.shm import Segment
from bruce.shm.schemas import STATE
ns, dur = sys.argv[1], float(sys.argv[2])
w = Segment.create("state", STATE, namespace=ns)
rng = np.random.default_rng(0)
rec = STATE.zeros()
print("ready", flush=True)
sys.stdin.readline()
nxt = time.monotonic(); t_end = nxt + dur; k = 0
while time.monotonic() < t_end:
    rec["tick"] = k; rec["t_ns"] = k * 2_000_000
    for f in ("p_wb", "v_wb", "w_bb", "p_wcom", "v_wcom", "dcm", "p_w_foot", "v_w_foot", "q_model", "v_model"):
        rec[f] = rec[f] + 1e-3 * rng.normal(size=rec[f].shape)
    rec["contact"] = [1, 1, (k // 150) % 2, (k // 150) % 2]
    w.write(rec); k += 1; nxt += 0.002
    now = time.monotonic()
    if nxt < now:
        nxt = now + 0.002
    time.sleep(nxt - now)
print(k, flush=True)
w.close(unlink=True)
"""


def run(encoding: str, duration: float, d: str) -> tuple[float, int, int]:
    ns = f"m20x{os.getpid()}"
    path = os.path.join(d, f"{encoding}-{duration:g}.mcap")
    wp = subprocess.Popen([sys.executable, "-c", WRITER, ns, str(duration + 3)], stdin=subprocess.PIPE,
                          stdout=subprocess.PIPE, text=True)
    assert wp.stdout.readline().strip() == "ready"
    rp = subprocess.Popen([sys.executable, "-m", "bruce.shm.record", "--robot", ns, path, "--segments", "state",
                           "--priority", "normal", "--encoding", encoding, "--duration", str(duration)],
                          stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    assert json.loads(rp.stdout.readline())["ready"]
    wp.stdin.write("go\n")
    wp.stdin.flush()
    out = rp.stdout.read()
    _pid, status, ru = os.wait4(rp.pid, 0)
    wp.wait()
    msgs = json.loads(out.splitlines()[-1])["messages"]
    return ru.ru_utime + ru.ru_stime, os.path.getsize(path), msgs


def main() -> None:
    short, long_, reps = (float(sys.argv[1]), float(sys.argv[2]), int(sys.argv[3])) if len(sys.argv) > 3 else (3.0, 13.0, 2)
    with tempfile.TemporaryDirectory() as d:
        for r in range(reps):
            rows = {}
            for enc in ("raw", "both", "protobuf"):
                c1, s1, m1 = run(enc, short, d)
                c2, s2, m2 = run(enc, long_, d)
                rows[enc] = {"cpu_ms_per_s": 1e3 * (c2 - c1) / (long_ - short),
                             "kB_per_s": (s2 - s1) / 1e3 / (long_ - short),
                             "records_per_s": (m2 - m1) / (long_ - short),
                             "cpu_us_per_record": 1e6 * (c2 - c1) / max(m2 - m1, 1)}
            print(json.dumps({"repeat": r, **rows}))


if __name__ == "__main__":
    main()
