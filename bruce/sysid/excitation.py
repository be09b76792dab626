"""Optimal excitation trajectories: a finite Fourier series per joint (dissertation refs [171, 172]).

Joint ``j`` follows, with ``w = 2 pi f0``,

    q_j(t) = q0_j + sum_{l=1..L} a_jl / (l w) sin(l w t) - b_jl / (l w) cos(l w t)   [rad],

periodic with period ``1/f0`` (so it can be repeated and averaged). The coefficients of the right leg minimize the
condition number of the identifiable part of the fixed-base joint-torque regressor (columns scaled to typical
parameter sizes, :func:`bruce.sysid.regressor.identifiable_basis`) subject to, at dense samples: the joint limits of
``config/robot.toml`` with a margin (including the knee-dependent ankle range), an excursion bound about the stand
pose, a joint velocity bound, and the nominal-model torque below a fraction of ``actuators.torque_max`` (all in
``config/sysid.toml``). Limits enter as a quadratic penalty; the result is checked exactly afterwards. The left leg
runs the same DH-angle trajectory half a period later (``(-1)^l`` on harmonic ``l``), which breaks the left/right
symmetry at no extra optimization cost.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from bruce.config import RobotConfig, require_keys
from bruce.errors import UserError
from bruce.sysid.params import robot_params
from bruce.sysid.regressor import (
    FixedBaseRegressor,
    body_columns,
    identifiable_basis,
    identified_bodies,
    param_scale,
)


@dataclass(frozen=True)
class FourierTrajectory:
    """Joint trajectories of both legs: ``offset`` (10) [rad], ``a``, ``b`` (10 x L) [rad/s], ``f0`` [Hz]."""

    f0: float
    offset: np.ndarray
    a: np.ndarray
    b: np.ndarray

    @property
    def period(self) -> float:
        return 1.0 / self.f0

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``q, dq, ddq`` (len(t) x 10) at times ``t`` [s]."""
        t = np.atleast_1d(np.asarray(t, float))
        w = 2 * np.pi * self.f0
        L = self.a.shape[1]
        lw = w * np.arange(1, L + 1)
        s, c = np.sin(np.outer(t, lw)), np.cos(np.outer(t, lw))  # N x L
        q = self.offset + (s / lw) @ self.a.T - (c / lw) @ self.b.T
        dq = c @ self.a.T + s @ self.b.T
        ddq = (-s * lw) @ self.a.T + (c * lw) @ self.b.T
        return q, dq, ddq

    def to_dict(self) -> dict:
        return {"base_frequency_hz": self.f0, "offset": self.offset.tolist(), "a": self.a.tolist(),
                "b": self.b.tolist()}

    @classmethod
    def from_dict(cls, d: dict) -> "FourierTrajectory":
        try:
            f0 = float(d["base_frequency_hz"])
            off = np.asarray(d["offset"], float)
            a = np.asarray(d["a"], float)
            b = np.asarray(d["b"], float)
        except (KeyError, TypeError, ValueError) as e:
            raise UserError(f"trajectory: missing or malformed field ({e})") from None
        if not (f0 > 0 and off.shape == (10,) and a.ndim == 2 and a.shape[0] == 10 and a.shape == b.shape
                and np.all(np.isfinite(a)) and np.all(np.isfinite(b)) and np.all(np.isfinite(off))):
            raise UserError("trajectory: need base_frequency_hz > 0, offset (10), a and b (10 x L), finite")
        return cls(f0, off, a, b)


@dataclass(frozen=True)
class ExcitationSettings:
    """``[excitation]`` of ``config/sysid.toml``."""

    f0: float                      # Hz, fundamental
    harmonics: int
    position_margin: float         # rad
    range_about_stand: np.ndarray  # rad (5)
    max_velocity: float            # rad/s
    torque_fraction: float
    samples: int
    check_samples: int

    KEYS = ("base_frequency_hz", "harmonics", "position_margin", "range_about_stand", "max_velocity",
            "torque_fraction", "samples_per_period", "check_samples_per_period")

    @classmethod
    def from_dict(cls, d: dict) -> "ExcitationSettings":
        """Every key of the table required (:func:`bruce.config.require_keys`)."""
        d = require_keys(d, cls.KEYS, "sysid.toml [excitation]")
        return cls(float(d["base_frequency_hz"]), int(d["harmonics"]), float(d["position_margin"]),
                   np.asarray(d["range_about_stand"], float), float(d["max_velocity"]), float(d["torque_fraction"]),
                   int(d["samples_per_period"]), int(d["check_samples_per_period"]))


def leg_bounds(robot: RobotConfig, s: ExcitationSettings) -> tuple[np.ndarray, np.ndarray]:
    """Per-leg-joint position bounds [rad]: limits minus margin, intersected with the excursion about stand."""
    lo = np.maximum(robot.joints.lower + s.position_margin, robot.joints.stand - s.range_about_stand)
    hi = np.minimum(robot.joints.upper - s.position_margin, robot.joints.stand + s.range_about_stand)
    return lo, hi


def both_legs(f0: float, offset: np.ndarray, a: np.ndarray, b: np.ndarray) -> FourierTrajectory:
    """Right-leg coefficients (5, 5 x L) -> both legs, the left half a period later."""
    sign = (-1.0) ** np.arange(1, a.shape[1] + 1)
    return FourierTrajectory(f0, np.concatenate([offset, offset]), np.vstack([a, a * sign]), np.vstack([b, b * sign]))


@dataclass
class _Problem:
    robot: RobotConfig
    s: ExcitationSettings
    reg: FixedBaseRegressor
    cols: np.ndarray
    basis: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    lim: np.ndarray
    t: np.ndarray
    t_check: np.ndarray

    def unpack(self, x: np.ndarray) -> FourierTrajectory:
        L = self.s.harmonics
        off = x[:5]
        a = x[5:5 + 5 * L].reshape(5, L)
        b = x[5 + 5 * L:].reshape(5, L)
        return both_legs(self.s.f0, off, a, b)

    def violations(self, traj: FourierTrajectory, t: np.ndarray) -> np.ndarray:
        """Non-negative violation amounts (0 = feasible) at times ``t``, right leg (the left is time-shifted)."""
        from bruce.model.limits import ankle_range

        q, dq, ddq = traj.evaluate(t)
        qr = q[:, :5]
        v = [np.maximum(self.lo - qr, 0).ravel(), np.maximum(qr - self.hi, 0).ravel(),
             np.maximum(np.abs(dq[:, :5]) - self.s.max_velocity, 0).ravel() * 0.1]
        m = self.s.position_margin
        ar = np.array([ankle_range(float(th4), self.lim) for th4 in qr[:, 3]])
        v.append(np.maximum(ar[:, 0] + m - qr[:, 4], 0))
        v.append(np.maximum(qr[:, 4] - ar[:, 1] + m, 0))
        tau = self.reg.torques(_nominal(self.robot), q, dq, ddq)[:, :5]
        tmax = self.s.torque_fraction * self.robot.actuators.torque_max
        v.append(np.maximum(np.abs(tau) - tmax, 0).ravel() * 0.1)
        return np.concatenate(v)

    def log_cond(self, traj: FourierTrajectory) -> float:
        q, dq, ddq = traj.evaluate(self.t)
        Y = self.reg.stack(q, dq, ddq)[:, self.cols] @ self.basis
        return 0.5 * _log_cond_sq(Y)

    def cost(self, x: np.ndarray) -> float:
        traj = self.unpack(x)
        v = self.violations(traj, self.t)
        return self.log_cond(traj) + 1e3 * float(v @ v)


def _log_cond_sq(Y: np.ndarray) -> float:
    """log of the squared condition number of a tall ``Y`` from the eigenvalues of its Gram matrix (a tall SVD is
    needlessly slow with some BLAS builds)."""
    e = np.linalg.eigvalsh(Y.T @ Y)
    return float(np.log(e[-1] / max(e[0], 1e-300)))


def _nominal(robot: RobotConfig) -> np.ndarray:
    return robot_params(robot)


def condition_number(robot: RobotConfig, traj: FourierTrajectory, samples: int = 100) -> float:
    """Condition number of the scaled identifiable regressor (both legs) over one period."""
    reg = FixedBaseRegressor.from_robot(robot)
    names = identified_bodies(robot)
    basis = identifiable_basis(reg, robot, names)
    t = np.linspace(0, traj.period, samples, endpoint=False)
    q, dq, ddq = traj.evaluate(t)
    Y = reg.stack(q, dq, ddq)[:, body_columns(names)] * param_scale(robot, names) @ basis
    return float(np.exp(0.5 * _log_cond_sq(Y)))


def feasibility_report(robot: RobotConfig, traj: FourierTrajectory, s: ExcitationSettings) -> dict:
    """Largest position-limit, velocity and torque figures of ``traj`` over a dense period (both legs)."""
    from bruce.model.limits import LegLimits

    reg = FixedBaseRegressor.from_robot(robot)
    t = np.linspace(0, traj.period, s.check_samples, endpoint=False)
    q, dq, ddq = traj.evaluate(t)
    tau = reg.torques(_nominal(robot), q, dq, ddq)
    lim = LegLimits.from_robot(robot)
    within = all(lim.within(q[k, i:i + 5]) for k in range(len(t)) for i in (0, 5))
    return {"within_limits": bool(within), "max_velocity": float(np.abs(dq).max()),
            "max_torque_nominal": float(np.abs(tau).max()),
            "q_min": q.min(axis=0).tolist(), "q_max": q.max(axis=0).tolist()}


def refine_start(prob: _Problem, iterations: int, x0: np.ndarray) -> tuple[tuple[bool, float], FourierTrajectory,
                                                                             float, bool]:
    """One start of :func:`optimize_excitation`: L-BFGS-B from ``x0``, shrunk to feasible; ``(sort key,
    trajectory, condition number, feasible)`` (module level, so that an executor can ship it to another process)."""
    from scipy.optimize import minimize

    res = minimize(prob.cost, x0, method="L-BFGS-B", options={"maxiter": iterations, "eps": 1e-5})
    traj, feasible = _shrink_to_feasible(prob, prob.unpack(res.x))
    c = float(np.exp(prob.log_cond(traj)))
    return (not feasible, c), traj, c, feasible


def optimize_excitation(robot: RobotConfig, s: ExcitationSettings, seed: int = 0, iterations: int = 60,
                        starts: int = 2, map_fn: Callable | None = None) -> tuple[FourierTrajectory, float, bool]:
    """Optimized excitation: ``(trajectory, condition number, feasible)``. ``starts`` random initial points (seeded),
    each refined by L-BFGS-B (finite differences) for ``iterations`` iterations; the best feasible one is kept.
    ``map_fn(f, items)``: how the (independent) starts are refined, e.g. on a Dask cluster (``bruce sysid plan
    --workers N``); default one after the other here. The result does not depend on it."""
    from bruce.model.limits import limit_params

    reg = FixedBaseRegressor.from_robot(robot)
    names = [n for n in identified_bodies(robot) if n.endswith("_r")]
    cols = body_columns(names)
    basis = identifiable_basis(reg, robot, names, seed=seed)
    scale = param_scale(robot, names)
    lo, hi = leg_bounds(robot, s)
    T = 1.0 / s.f0
    prob = _Problem(robot, s, reg, cols, scale[:, None] * basis, lo, hi, limit_params(robot),
                    np.linspace(0, T, s.samples, endpoint=False), np.linspace(0, T, s.check_samples, endpoint=False))
    rng = np.random.default_rng(seed)
    L = s.harmonics
    w = 2 * np.pi * s.f0
    x0s = []
    for _ in range(starts):
        # amplitudes a/(l w) start at a fraction of the half range, split over the harmonics
        half = 0.5 * (hi - lo)
        amp = rng.uniform(-1, 1, size=(2, 5, L)) * (0.35 * half[None, :, None] / L) * (w * np.arange(1, L + 1))
        x0s.append(np.concatenate([0.5 * (lo + hi), amp[0].ravel(), amp[1].ravel()]))
    one = functools.partial(refine_start, prob, iterations)
    best = None
    for r in (map_fn(one, x0s) if map_fn is not None else map(one, x0s)):
        if best is None or r[0] < best[0]:      # strict: the first of equal starts, as in start order
            best = r
    assert best is not None
    return best[1], best[2], best[3]


def _shrink_to_feasible(prob: _Problem, traj: FourierTrajectory, factor: float = 0.98,
                        tries: int = 60) -> tuple[FourierTrajectory, bool]:
    """Scale the harmonics down (the offset stays) until no limit is violated at the check samples (the penalty
    leaves small violations)."""
    for _ in range(tries):
        if float(np.max(prob.violations(traj, prob.t_check), initial=0.0)) <= 0.0:
            return traj, True
        traj = FourierTrajectory(traj.f0, traj.offset, traj.a * factor, traj.b * factor)
    return traj, False


def random_trajectory(robot: RobotConfig, s: ExcitationSettings, seed: int, f0: float | None = None,
                      shrink: float = 0.8) -> FourierTrajectory:
    """A random feasible Fourier trajectory (held-out validation motion): random coefficients scaled down until
    every limit of :class:`ExcitationSettings` holds."""
    from bruce.model.limits import limit_params

    f0 = s.f0 * 0.73 if f0 is None else f0
    s2 = ExcitationSettings(**{**s.__dict__, "f0": f0})
    reg = FixedBaseRegressor.from_robot(robot)
    lo, hi = leg_bounds(robot, s2)
    prob = _Problem(robot, s2, reg, np.arange(0), np.zeros((0, 0)), lo, hi, limit_params(robot),
                    np.zeros(0), np.linspace(0, 1 / f0, s2.check_samples, endpoint=False))
    rng = np.random.default_rng(seed)
    L = s2.harmonics
    w = 2 * np.pi * f0
    half = 0.5 * (hi - lo)
    base = rng.uniform(-1, 1, size=(2, 5, L)) * (half[None, :, None] / L) * (w * np.arange(1, L + 1))
    off = 0.5 * (lo + hi)
    for _ in range(40):
        traj = both_legs(f0, off, base[0], base[1])
        if float(np.max(prob.violations(traj, prob.t_check), initial=0.0)) <= 0.0:
            return traj
        base = base * shrink
    raise RuntimeError("no feasible random trajectory found")
