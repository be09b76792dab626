"""The component contract shared by every runner.

A component declares the blackboard segments it reads (``inputs``) and writes (``outputs``) and does its work in
``step(tick, t, inputs) -> outputs`` without any I/O. In lockstep the runner calls ``step`` once per simulator tick,
when the ``trigger`` input of that tick has arrived; the other inputs are read as they are (they are guaranteed to
belong to the same tick by the order of the pipeline driver -> estimation -> high level -> low level -> driver).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np


class Component:
    """Base class: subclasses set the class attributes and implement :meth:`step`."""

    name: str = ""
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()
    trigger: str | None = None     # input whose new record starts a step (None: the component is the clock)
    rate_hz: float = 500.0
    # lockstep and inline schedule on the driver's ticks (issue 22's --wbc-rate, bruce.threads.stack.apply_rates):
    # step at ticks k % every == 0; sync (input, n): at tick k also wait for that input of tick k - k % n
    every: int = 1
    sync: tuple[str, int] | None = None

    def warmup(self) -> None:
        """Component-specific priming before the first real tick (default: nothing). Controller processes of the
        real-time runner are also warmed as a whole by :func:`bruce.threads.warmup.warm_up_controllers`."""

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void]) -> dict[str, np.void]:
        raise NotImplementedError

    def safe_outputs(self, tick: int, t: float) -> dict[str, np.void]:
        """What to publish when stopping (e.g. a damping command). Default: nothing."""
        return {}
