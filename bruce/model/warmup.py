"""Load (or compile) every numba kernel of :mod:`bruce.model` once, before a real-time loop starts.

Importing this module calls :func:`warm_up` (the package ``bruce`` itself stays light: nothing is compiled at its
import). A control process does ``import bruce.model.warmup`` (or calls :func:`warm_up`, which is idempotent) during
start-up; after that no kernel call compiles or reads the on-disk cache. Kernels use ``cache=True``: the first
process on a machine compiles (about a second per module), later ones load from ``__pycache__`` (a few ms per
kernel plus numba's one-off LLVM initialisation); set ``NUMBA_CACHE_DIR`` for a read-only install.

Kernels are specialised on argument types: pass C-contiguous float64 arrays (as here), Python ints for ``leg`` and
``point`` and a bool for ``check_limits``; a non-contiguous view (e.g. ``R[:, 0]``) would compile a new version at
its first call.
"""

from __future__ import annotations

import time

import numpy as np

_done: dict[str, float] = {}


def warm_up() -> dict[str, float]:
    """Call each jitted kernel once on dummy data. Returns ``{"seconds": ...}`` of the first call (0 later)."""
    if _done:
        return {"seconds": 0.0}
    t0 = time.perf_counter()
    from bruce.model import actuator, ik, kinematics, limits, wholebody

    kin = np.array([0.03, 0.075, 0.04, 0.0, 0.2, 0.2, 0.024, 0.05, 0.035])
    lim = np.array([-np.pi, 0.7, -0.4, -2.5, -1.5, 0.0, 2.4, 2.5, 0.25, 1.5, 2.0, -1.0, 0.0, -1.0, -1.0, 1.0, 1.0])
    th = np.array([-np.pi / 2, np.pi / 2, 0.5, -1.0, 0.5])
    td = np.ones(5)
    p = np.zeros((4, 3))
    R = np.zeros((3, 3))
    Jv = np.zeros((4, 3, 5))
    Jw = np.zeros((3, 5))
    dJv = np.zeros((4, 3, 5))
    dJw = np.zeros((3, 5))
    kinematics.leg_fk(th, kin, 0, p, R)
    kinematics.leg_fk_jac(th, kin, 0, p, R, Jv, Jw)
    kinematics.leg_fk_jac_dot(th, td, kin, 0, p, R, Jv, Jw, dJv, dJw)
    q3 = np.zeros(3)
    kinematics.point_fk(th, kin, 0, 0.024, 0.0, q3)
    kinematics.point_offsets(kin, 0)
    out5 = np.zeros(5)
    ik.leg_ik(p[1].copy(), R[:, 0].copy(), kin, lim, 0, 1, True, out5)
    limits.violation(th, lim, 1e-9)
    limits.clamp_into(th, lim, out5)
    limits.ankle_range(-1.0, lim)
    x10 = np.zeros(10)
    y10 = np.zeros(10)
    for f in (actuator.joint_from_actuator_pos, actuator.actuator_from_joint_pos, actuator.joint_from_actuator_vel,
              actuator.actuator_from_joint_vel, actuator.actuator_from_joint_torque,
              actuator.joint_from_actuator_torque):
        f(x10, y10)
    wholebody.wholebody(np.eye(3), np.zeros(3), np.zeros(16), np.r_[th, th], kin, np.zeros((2, 4, 3)),
                        np.zeros((2, 4, 3, 16)), np.zeros((2, 4, 3)), np.zeros((2, 3, 3)), np.zeros((2, 3, 16)),
                        np.zeros((2, 3)))
    _done["seconds"] = time.perf_counter() - t0
    return {"seconds": _done["seconds"]}


warm_up()
