"""The seqlock helper compiled for aarch64 has its barriers where the protocol needs them.

We have no ARM machine here, so this checks the generated code instead: cross-compile bruce/shm/_seqlock.c with
``aarch64-linux-gnu-gcc`` (Debian's gcc-aarch64-linux-gnu) and read the disassembly. Writer: odd store, then a
full barrier (``dmb ish``) before the payload copy, then store-release (``stlr``) of the even sequence, then a
barrier before reading the waiter count. Reader: load-acquire (``ldar``) of the sequence before the copy, and a
load barrier (``dmb ishld``) after it, before re-reading the sequence. Skipped without the cross compiler.
"""

from __future__ import annotations

import re
import shutil
import subprocess
import sysconfig
from pathlib import Path

import pytest

import bruce.shm

CC, OBJDUMP = "aarch64-linux-gnu-gcc", "aarch64-linux-gnu-objdump"
SRC = Path(bruce.shm.__file__).with_name("_seqlock.c")

pytestmark = pytest.mark.skipif(shutil.which(CC) is None or shutil.which(OBJDUMP) is None,
                                reason="no aarch64 cross compiler (apt-get install gcc-aarch64-linux-gnu)")


@pytest.fixture(scope="module")
def disassembly(tmp_path_factory) -> str:
    obj = tmp_path_factory.mktemp("a64") / "seqlock.o"
    subprocess.run([CC, "-O2", "-std=gnu11", "-fPIC", "-I", sysconfig.get_paths()["include"], "-c", str(SRC),
                    "-o", str(obj)], check=True, capture_output=True)
    return subprocess.run([OBJDUMP, "-dr", str(obj)], check=True, capture_output=True, text=True).stdout


def events(dis: str, func: str) -> list[str]:
    """The barrier / acquire / release instructions and calls of ``func``, in program order."""
    m = re.search(rf"<{func}>:\n(.*?)(?:\n\n|\Z)", dis, re.S)
    assert m, func
    out = []
    for line in m.group(1).splitlines():
        if "R_AARCH64_CALL26" in line:
            out.append("call " + line.split()[-1])
        else:
            for ins in ("dmb\tishld", "dmb\tish", "ldar", "stlr"):
                if f"\t{ins}" in line:
                    out.append(ins.replace("\t", " "))
                    break
    return out


def test_writer_barriers(disassembly):
    ev = events(disassembly, "Seqlock_write")
    i_copy = ev.index("call memcpy")
    assert "dmb ish" in ev[:i_copy]  # odd sequence ordered before the payload stores
    after = ev[i_copy:]
    assert after.index("stlr") < after.index("dmb ish")  # release of the even sequence, then the fence
    assert after.count("stlr") >= 2  # sequence and futex word


def test_reader_barriers(disassembly):
    ev = events(disassembly, "Seqlock_read_into")
    i_copy = ev.index("call memcpy")
    assert "ldar" in ev[:i_copy]  # load-acquire of the sequence before the copy
    assert "dmb ishld" in ev[i_copy:]  # the copy completes before the sequence is re-read


def test_waiter_uses_acquire_loads(disassembly):
    ev = events(disassembly, "Seqlock_wait")
    assert ev.count("ldar") >= 2 and any(e.startswith("call __aarch64_ldadd4") or e == "dmb ish" for e in ev)
