"""Swing-foot (ankle) reference trajectories re-generated every tick (dissertation 4.4.5, eqs 4.33-4.42).

World frame, SI units. Horizontal x/y: at each tick ``t0`` a fifth-order polynomial is re-solved from the current
reference state ``(p, v, a)(t0)`` of the previously generated trajectory to the planned foothold at the planned
touchdown time ``T`` with zero velocity and acceleration (4.36-4.41), so position, velocity and acceleration stay
continuous however the planner moves the foothold or the timing. Vertical z: the same re-generation toward a fixed
apex ``z_apex`` (zero velocity/acceleration) until the apex time ``t_apex``, then toward the landing height
``z_land`` at ``T``. After ``T`` (no contact yet) the foot holds x/y and keeps descending at ``descent_speed``.

The polynomial is solved in local time ``s = t - t0`` (numerically the same as 4.42, which is written in absolute
time and is ill-conditioned for large ``t``). When less than ``min_horizon`` is left, the last polynomial is kept.

Use (``t`` is the time since lift-off; the stance-ankle-relative heights are added by the caller)::

    sw = SwingTrajectory(t_apex=0.10)
    sw.start(p_ankle_world_at_liftoff)
    p, v, a = sw.update(t, foothold_xyz_xy, T_touchdown, z_apex, z_land)     # every tick
"""

from __future__ import annotations

import numpy as np


def quintic_coeffs(p0: float, v0: float, a0: float, p1: float, v1: float, a1: float, h: float) -> np.ndarray:
    """Coefficients ``c0..c5`` (local time from 0 to ``h``) of the quintic with the given boundary states."""
    h2, h3 = h * h, h * h * h
    d = p1 - p0
    c3 = (20.0 * d - (8.0 * v1 + 12.0 * v0) * h - (3.0 * a0 - a1) * h2) / (2.0 * h3)
    c4 = (-30.0 * d + (14.0 * v1 + 16.0 * v0) * h + (3.0 * a0 - 2.0 * a1) * h2) / (2.0 * h3 * h)
    c5 = (12.0 * d - 6.0 * (v1 + v0) * h + (a1 - a0) * h2) / (2.0 * h3 * h2)
    return np.array([p0, v0, 0.5 * a0, c3, c4, c5])


def quintic_eval(c: np.ndarray, s: float) -> tuple[float, float, float]:
    """Position, velocity and acceleration of a quintic ``c`` at local time ``s``."""
    p = c[0] + s * (c[1] + s * (c[2] + s * (c[3] + s * (c[4] + s * c[5]))))
    v = c[1] + s * (2.0 * c[2] + s * (3.0 * c[3] + s * (4.0 * c[4] + s * 5.0 * c[5])))
    a = 2.0 * c[2] + s * (6.0 * c[3] + s * (12.0 * c[4] + s * 20.0 * c[5]))
    return p, v, a


class SwingTrajectory:
    """Stateful quintic swing-ankle reference (see the module docstring). ``t`` is the time since lift-off [s]."""

    def __init__(self, t_apex: float, descent_speed: float = 0.5, min_horizon: float = 0.004) -> None:
        if not (t_apex > 0 and descent_speed >= 0 and min_horizon > 0):
            raise ValueError("t_apex and min_horizon must be > 0, descent_speed >= 0")
        self.t_apex = float(t_apex)
        self.descent_speed = float(descent_speed)
        self.min_horizon = float(min_horizon)
        self._c = np.zeros((3, 6))      # per axis
        self._t0 = np.zeros(3)          # local-time origin per axis
        self._z_phase = 0               # 0 rising to apex, 1 descending
        self._landed_at: float | None = None
        self._p_end = np.zeros(3)

    def start(self, p: np.ndarray, v: np.ndarray | None = None, a: np.ndarray | None = None) -> None:
        """Begin a swing at lift-off (``t = 0``) from ankle position ``p`` (velocity/acceleration default 0)."""
        p = np.asarray(p, float)
        v = np.zeros(3) if v is None else np.asarray(v, float)
        a = np.zeros(3) if a is None else np.asarray(a, float)
        self._c[:] = 0.0
        self._c[:, 0], self._c[:, 1], self._c[:, 2] = p, v, 0.5 * a
        self._t0[:] = 0.0
        self._z_phase = 0
        self._landed_at = None

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The current reference at ``t`` without re-generating."""
        p, v, a = np.empty(3), np.empty(3), np.empty(3)
        for i in range(3):
            p[i], v[i], a[i] = quintic_eval(self._c[i], t - self._t0[i])
        if self._landed_at is not None:
            p[:] = self._p_end
            dt = t - self._landed_at
            p[2] -= self.descent_speed * dt
            v[:] = 0.0
            v[2] = -self.descent_speed
            a[:] = 0.0
        return p, v, a

    def update(self, t: float, target_xy: np.ndarray, T: float, z_apex: float,
               z_land: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Re-generate toward foothold ``target_xy`` (world) at touchdown time ``T`` (since lift-off) with apex height
        ``z_apex`` and landing height ``z_land`` (world z); returns ``(p, v, a)`` at ``t``."""
        if self._landed_at is not None:
            return self.state(t)
        if t >= T:
            p, _, _ = self.state(T)
            self._p_end = p
            self._landed_at = T
            return self.state(t)
        p, v, a = self.state(t)
        h = T - t
        if h > self.min_horizon:
            for i in range(2):
                self._c[i] = quintic_coeffs(p[i], v[i], a[i], float(target_xy[i]), 0.0, 0.0, h)
                self._t0[i] = t
        t_apex = min(self.t_apex, T - self.min_horizon)
        if self._z_phase == 0 and t >= t_apex:
            self._z_phase = 1
        if self._z_phase == 0:
            ha = t_apex - t
            if ha > self.min_horizon:
                self._c[2] = quintic_coeffs(p[2], v[2], a[2], z_apex, 0.0, 0.0, ha)
                self._t0[2] = t
        elif h > self.min_horizon:
            self._c[2] = quintic_coeffs(p[2], v[2], a[2], z_land, 0.0, 0.0, h)
            self._t0[2] = t
        return p, v, a
