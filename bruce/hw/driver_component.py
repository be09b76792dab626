"""The hardware driver as a component of the driver contract (the same shape as
:class:`bruce.threads.sim_driver.SimDriverComponent` and :class:`bruce.threads.hil_driver.HilDriverComponent`).

``inputs`` ``command_joints`` and ``user`` (its ``estop``), ``outputs`` ``sense`` and ``joints``; the component is
the clock of its process (``trigger = None``, ``rate_hz`` = ``config/hardware.toml`` ``driver.rate_hz``).
``step(tick, t, inputs, written_ns=..., now_ns=..., force_damping=False)`` runs one bus cycle of
:class:`bruce.hw.driver.HardwareDriver`: ``written_ns["command_joints"]`` is the time the blackboard layer recorded
at the command's write and ``now_ns`` the receiver's clock on the same time base (on the robot: the segment header's
monotonic write time and ``time.monotonic_ns()``); a stamp inside the record is never used. ``force_damping`` is the
supervisor's verdict (host damping while it holds); ``user.estop`` latches hardware damping. :meth:`stop` always
ends in damping. It does no shared-memory I/O itself (the process loop reads and publishes the records); it lives
in ``bruce.hw`` and so follows the component shape without importing ``bruce.threads`` (layers import downwards).
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

from bruce.hw.driver import HardwareDriver, StepOutput
from bruce.shm.schemas import JOINTS, SENSE


class HardwareDriverComponent:
    name = "driver"
    inputs: tuple[str, ...] = ("command_joints", "user")
    outputs: tuple[str, ...] = ("sense", "joints")
    trigger: str | None = None

    def __init__(self, driver: HardwareDriver, skip_ramp: bool = False) -> None:
        self.drv = driver
        self.rate_hz = float(driver.s.rate_hz)
        self.skip_ramp = skip_ramp
        self.sense = SENSE.zeros()
        self.joints = JOINTS.zeros()
        self.last: StepOutput | None = None
        self.report: dict[str, object] = {}

    def warmup(self) -> None:
        """Nothing to prime: the devices are configured by :meth:`start`."""

    def start(self) -> dict[str, np.void]:
        """Configure and enable the devices (:meth:`HardwareDriver.start`); no records before the first cycle."""
        self.report = self.drv.start(skip_ramp=self.skip_ramp)
        return {}

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void | None], *, written_ns: Mapping[str, int],
             now_ns: int, force_damping: bool = False) -> dict[str, np.void]:
        cmd = inputs.get("command_joints")
        user = inputs.get("user")
        estop = user is not None and bool(user["estop"])
        self.last = out = self.drv.step(cmd, None if cmd is None else int(written_ns["command_joints"]), int(now_ns),
                                        user_estop=estop, force_damping=force_damping)
        for rec, values in ((self.sense, out.sense), (self.joints, out.joints)):
            for k, v in values.items():
                rec[k] = v
        return {"sense": self.sense, "joints": self.joints}

    def safe_outputs(self, tick: int, t: float) -> dict[str, np.void]:
        """A driver publishes measurements, never commands: nothing (it damps in :meth:`stop`)."""
        return {}

    def stop(self) -> None:
        """End in damping (always), then idle the IMU board."""
        self.drv.stop()

    def health(self) -> dict[str, object]:
        return self.drv.health()
