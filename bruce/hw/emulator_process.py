"""Run a BEAR chain emulator in its own process (so timing the driver does not include the emulator's Python
work in the same interpreter): used by the ``bus_cycle`` and ``pybear_style`` benchmarks. After the block,
:attr:`EmulatorProcess.rx_log` / :attr:`EmulatorProcess.tx_log` hold when each request was read and each reply
written (CLOCK_MONOTONIC ns, comparable across processes) and :attr:`EmulatorProcess.rt_error` whether SCHED_FIFO was refused."""

from __future__ import annotations

import multiprocessing as mp

from bruce.hw.bear_emulator import BearChainEmulator


def _child(conn, ids, kt, rt_priority) -> None:
    import gc


    gc.disable()  # no collection pauses in the device thread (it makes no reference cycles worth collecting)

    emu = BearChainEmulator(ids, kt=kt, rt_priority=rt_priority, reply_first=True)  # wall-clock physics
    emu.tx_log, emu.rx_log = [], []
    emu.start()
    conn.send(emu.port)
    try:
        conn.recv()  # any message (or EOF) = stop
    except EOFError:
        pass
    emu.stop()
    try:  # what the parent may want to know: when each reply left (CLOCK_MONOTONIC ns), SCHED_FIFO refused?
        conn.send({"tx_log": emu.tx_log, "rx_log": emu.rx_log, "rt_error": emu.rt_error})
    except (BrokenPipeError, OSError):
        pass


class EmulatorProcess:
    """``with EmulatorProcess(ids, kt) as port: ...`` runs the emulator in a forked child until the block ends."""

    def __init__(self, ids: tuple[int, ...], kt: float, rt_priority: int | None = None) -> None:
        self.ids, self.kt, self.rt_priority = ids, kt, rt_priority
        self._proc = None
        self._conn = None
        self.tx_log: list[int] = []
        self.rx_log: list[int] = []
        self.rt_error: str | None = None

    def __enter__(self) -> str:
        self.tx_log, self.rx_log, self.rt_error = [], [], None
        ctx = mp.get_context("fork")
        parent, child = ctx.Pipe()
        self._proc = ctx.Process(target=_child, args=(child, self.ids, self.kt, self.rt_priority), daemon=True)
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
                if self._conn.poll(10.0):
                    info = self._conn.recv()
                    self.tx_log, self.rx_log, self.rt_error = info["tx_log"], info["rx_log"], info["rt_error"]
            except (BrokenPipeError, OSError, EOFError):
                pass
            self._conn = None
        if self._proc is not None:
            self._proc.join(5.0)
            if self._proc.is_alive():
                self._proc.terminate()
                self._proc.join(5.0)
