"""Injectable faults for the emulators, and a count of every fault actually injected (so tests can check that
each one was detected and counted by the driver).

Rates are probabilities: ``corrupt`` per byte sent by the device, ``drop``, ``delay``, ``wrong_id`` and
``garbage`` per reply packet (per data frame for the IMU board). ``missing`` lists devices that never answer,
``error_bits`` forces bits into a BEAR's ERR byte, ``dead`` silences the whole device.
"""

from __future__ import annotations

import random
from collections import Counter
from dataclasses import dataclass, field

KINDS = ("corrupt", "drop", "delay", "wrong_id", "garbage")


@dataclass
class Faults:
    corrupt: float = 0.0
    drop: float = 0.0
    delay: float = 0.0
    delay_s: float = 0.01
    wrong_id: float = 0.0
    garbage: float = 0.0
    missing: set[int] = field(default_factory=set)
    error_bits: dict[int, int] = field(default_factory=dict)
    dead: bool = False
    seed: int = 0
    injected: Counter = field(default_factory=Counter)

    def __post_init__(self) -> None:
        self._rng = random.Random(self.seed)

    @classmethod
    def parse(cls, specs: list[str] | tuple[str, ...], seed: int = 0) -> "Faults":
        """From ``["corrupt:0.005", "drop:0.01"]`` (the ``--inject KIND:RATE`` syntax)."""
        f = cls(seed=seed)
        for s in specs:
            kind, _, rate = s.partition(":")
            if kind not in KINDS:
                raise ValueError(f"unknown fault kind {kind!r} (one of {', '.join(KINDS)})")
            try:
                r = float(rate)
            except ValueError:
                raise ValueError(f"bad rate in {s!r}") from None
            if not 0.0 <= r <= 1.0:
                raise ValueError(f"rate must be in [0, 1]: {s!r}")
            setattr(f, kind, r)
        return f

    def hit(self, kind: str) -> bool:
        """Draw whether fault ``kind`` happens now; counts it when it does."""
        rate = getattr(self, kind)
        if rate > 0.0 and self._rng.random() < rate:
            self.injected[kind] += 1
            return True
        return False

    def corrupt_bytes(self, data: bytes) -> bytes:
        """Flip one random bit in each byte selected at rate ``corrupt``; counts corrupted packets and bytes."""
        if self.corrupt <= 0.0:
            return data
        out = None
        rng = self._rng
        for i in range(len(data)):
            if rng.random() < self.corrupt:
                if out is None:
                    out = bytearray(data)
                out[i] ^= 1 << rng.randrange(8)
                self.injected["corrupt_bytes"] += 1
        if out is None:
            return data
        self.injected["corrupt"] += 1
        return bytes(out)

    def garbage_bytes(self) -> bytes:
        n = self._rng.randrange(1, 12)
        return bytes(self._rng.randrange(256) for _ in range(n))

    def randrange(self, n: int) -> int:
        return self._rng.randrange(n)
