"""The HIL driver process: ``python -m bruce.hw.hil_process ARGS`` is ``python -m bruce.threads.process driver
--driver hil ARGS`` (the one process loop, :mod:`bruce.threads.process`), kept as a name for scripts.

The driver is :class:`bruce.hw.hil_component.HilDriverComponent`: the stack's commands reach simulated BEARs through
the real serial protocol and driver, and the readings come back the same way.
"""

from __future__ import annotations

import sys

from bruce.threads.process import main as process_main


def main(argv: list[str] | None = None) -> int:
    return process_main(["driver", "--driver", "hil", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
