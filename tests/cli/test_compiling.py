"""The first-run notice: one line when numba compiles, nothing when nothing compiles."""

from __future__ import annotations

import io

import numba
from numba.core import event as numba_event

from bruce.cli.compiling import install_compile_notice


def test_one_line_for_the_first_compilation_and_none_after():
    out = io.StringIO()
    notice = install_compile_notice("bruce sim", out)
    try:
        assert out.getvalue() == ""                       # nothing compiled yet: nothing said

        @numba.njit(cache=False)
        def add(a, b):
            return a + b

        add(1, 2)           # compiles (int64, int64)
        add(1.0, 2.0)       # compiles (float64, float64)
        add(3, 4)           # already compiled: no event
        notice.finish()
    finally:
        numba_event.unregister("numba:compile", notice)
    lines = out.getvalue().splitlines()
    assert lines == ["bruce sim: compiling numba kernels (the first run after an install: about 30 s of CPU, cached "
                     "for later runs)"]
    assert notice.started == notice.done == 2
