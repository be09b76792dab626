"""The inline runner: every component stepped in pipeline order inside one process, no shared memory.

Same components, same order and same records as the lockstep process runner, so both give the same outcome.
"""

from __future__ import annotations

from typing import Callable, Sequence

import numpy as np

from bruce.shm.schemas import SCHEMAS
from bruce.threads.component import Component
from bruce.threads.loop import driver_step


def stamp(rec: np.void, tick: int, t_ns: int) -> None:
    """Set the ``tick`` and ``t_ns`` fields of a record (where the schema has them)."""
    names = rec.dtype.names
    if "tick" in names:
        rec["tick"] = tick
    if "t_ns" in names:
        rec["t_ns"] = t_ns


def run_inline(driver, components: Sequence[Component], n_ticks: int,
               on_tick: Callable[[int, dict[str, np.void]], bool] | None = None, gate=None) -> dict[str, np.void]:
    """Run ``n_ticks`` control ticks. ``driver`` is the clock (``start()``, ``step(tick, t, inputs)``, ``t``);
    ``components`` run in order after it each tick. ``on_tick(k, blackboard)`` may return True to stop early.
    ``gate``: a :class:`bruce.threads.loop.Gate` applied to the driver's inputs, as the process driver's loop does
    (the fall rule: damping from the tick a fall is detected). Returns the final blackboard (segment name -> record)."""
    bb: dict[str, np.void] = {name: s.zeros() for name, s in SCHEMAS.items()}
    bb.update(driver.start())
    written = {name: 0 for name in bb}   # the blackboard layer's write time of each record (stack tick time, ns)
    # a component steps at the ticks k % every == 0 (Component.every; a wrapper without it: every tick), as the
    # lockstep process loop does
    every = [int(getattr(c, "every", 1)) for c in components]
    for k in range(n_ticks):
        t_ns = int(round(driver.t * 1e9))
        t = t_ns * 1e-9              # exactly what a process reads from a record stamp: inline == lockstep
        for c, e in zip(components, every):
            if k % e:
                continue
            out = c.step(k, t, {name: bb[name] for name in c.inputs})
            for name, rec in out.items():
                stamp(rec, k, t_ns)
                bb[name] = rec
                written[name] = t_ns
        inputs = {name: bb[name] for name in driver.inputs}
        damp = gate.apply(inputs) if gate is not None else False
        bb.update(driver_step(driver, k + 1, t, inputs, written, t_ns, damp))
        if on_tick is not None and on_tick(k, bb):
            break
    return bb
