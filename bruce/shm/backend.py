"""Choose the seqlock implementation: the compiled helper (real barriers, any CPU) or the x86-64-only fallback.

``BRUCE_SHM_BACKEND=python`` forces the fallback (tests use it to exercise both); ``BRUCE_SHM_ALLOW_UNSAFE=1``
allows the fallback on a CPU without total store order (not recommended: torn reads become possible).
"""

from __future__ import annotations

import os
import platform
from types import ModuleType

from bruce.shm import _pyseqlock
from bruce.shm import layout as L

TSO_MACHINES = ("x86_64", "amd64", "i686", "i386")


HELPER_VERSION = 4  # must equal HELPER_VERSION in _seqlock.c


def _check_offsets(mod: ModuleType) -> None:
    if getattr(mod, "HELPER_VERSION", None) != HELPER_VERSION:
        raise ImportError(f"bruce.shm._seqlock is version {getattr(mod, 'HELPER_VERSION', '?')}, this bruce needs "
                          f"{HELPER_VERSION}: rebuild it with `pip install -e .`")
    for name in ("OFF_SEQ", "OFF_FUTEX", "OFF_T_STAMP", "OFF_T_MONO", "OFF_WRITE_COUNT", "OFF_HEARTBEAT",
                 "OFF_WAITERS"):
        if getattr(mod, name) != getattr(L, name):
            raise ImportError(f"bruce.shm._seqlock was built for another header layout ({name}); reinstall bruce")


def backend_name() -> str:
    """``"c"`` (compiled helper) or ``"python"`` (fallback), the one :func:`seqlock_class` returns."""
    return "python" if seqlock_class().__module__.endswith("_pyseqlock") else "c"


def seqlock_class() -> type:
    """The ``Seqlock`` class to use on this machine; raises RuntimeError if only an unsafe choice is left."""
    want = os.environ.get("BRUCE_SHM_BACKEND", "").lower()
    if want != "python":
        try:
            from bruce.shm import _seqlock  # type: ignore[attr-defined]

            _check_offsets(_seqlock)
            return _seqlock.Seqlock
        except ImportError as e:
            if want == "c":
                raise RuntimeError(f"BRUCE_SHM_BACKEND=c but the compiled helper is missing: {e}") from None
            if "rebuild" in str(e):
                import warnings

                warnings.warn(f"{e}; using the pure-Python seqlock meanwhile", RuntimeWarning, stacklevel=2)
    machine = platform.machine().lower()
    if machine not in TSO_MACHINES and os.environ.get("BRUCE_SHM_ALLOW_UNSAFE") != "1":
        raise RuntimeError(
            f"bruce.shm: the compiled seqlock helper (bruce/shm/_seqlock.c) is not built and this CPU ({machine}) "
            "has a weak memory model, where the pure-Python seqlock can return torn records. Install a C compiler "
            "and the Python headers, then `pip install -e .` again (or set BRUCE_SHM_ALLOW_UNSAFE=1).")

    return _pyseqlock.Seqlock
