"""Run a BEAR chain emulator in its own process (so timing the driver does not include the emulator's Python
work in the same interpreter): used by the ``bus_cycle`` benchmark."""

from __future__ import annotations

import multiprocessing as mp


def _child(conn, ids, kt) -> None:
    from bruce.hw.bear_emulator import BearChainEmulator

    emu = BearChainEmulator(ids, kt=kt).start()
    conn.send(emu.port)
    try:
        conn.recv()  # any message (or EOF) = stop
    except EOFError:
        pass
    emu.stop()


class EmulatorProcess:
    """``with EmulatorProcess(ids, kt) as port: ...`` runs the emulator in a forked child until the block ends."""

    def __init__(self, ids: tuple[int, ...], kt: float) -> None:
        self.ids, self.kt = ids, kt
        self._proc = None
        self._conn = None

    def __enter__(self) -> str:
        ctx = mp.get_context("fork")
        parent, child = ctx.Pipe()
        self._proc = ctx.Process(target=_child, args=(child, self.ids, self.kt), daemon=True)
        self._proc.start()
        self._conn = parent
        if not parent.poll(10.0):
            self.__exit__()
            raise RuntimeError("emulator process did not start")
        return parent.recv()

    def __exit__(self, *exc: object) -> None:
        if self._conn is not None:
            try:
                self._conn.send("stop")
            except (BrokenPipeError, OSError):
                pass
        if self._proc is not None:
            self._proc.join(5.0)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(5.0)
