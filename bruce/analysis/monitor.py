"""The pure gain-monitor component: BRUCE's estimated pose -> horizontal gain matrices and norms per stance leg.

No I/O, no clocks: :class:`GainMonitor` owns preallocated buffers and one :class:`BruceGains`; a process
(:mod:`bruce.threads.gain_monitor`) or a test steps it. Inputs are the base orientation (world <- base
quaternion, x y z w) and the 10 DH joint angles; the base position does not change any gain.
"""

from __future__ import annotations

import numpy as np

from bruce.analysis.bruce_gains import NA, BruceGains, LegGains
from bruce.config import RobotConfig
from bruce.enums import LEGS


class GainMonitor:
    """Computes, for both stance legs, ``va`` and ``ma`` (and ``wa``, ``oa``) 2x10 gain matrices (rows world x,
    y) and their norms (see :class:`bruce.analysis.bruce_gains.LegGains`). ``compute`` allocates nothing."""

    inputs = ("state", "joints")
    outputs = ("gains",)
    rate_hz = 50.0

    def __init__(self, robot: RobotConfig) -> None:
        self.gains = BruceGains(robot)
        self.q = np.zeros(17)
        self.q[6] = 1.0

    def compute(self, quat_wb_xyzw: np.ndarray, theta: np.ndarray,
                legs: tuple[str, ...] = LEGS) -> dict[str, LegGains]:
        """Gains for each leg in ``legs`` taken as the stance leg (arrays reused by the next call)."""
        q = self.q
        q[3:7] = quat_wb_xyzw
        n = np.sqrt(q[3] * q[3] + q[4] * q[4] + q[5] * q[5] + q[6] * q[6])
        if not n > 1e-9:
            q[3:7] = (0.0, 0.0, 0.0, 1.0)
        else:
            q[3:7] /= n
        q[7:7 + NA] = theta
        return self.gains.compute(q, legs)
