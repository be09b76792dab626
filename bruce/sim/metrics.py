"""Scenario outcome metrics computed from simulator ground truth (pure; fed once per control tick).

Definitions (documented once, used by ``bruce sim`` and the tests):

- **fell**: at any time the whole-body CoM is below ``com_height_fraction`` (60 %) of the robot's nominal standing
  height above the ground (:func:`bruce.model.stand.stand_com_height`), or the torso tilt (angle between the base z
  axis and world z) exceeds ``tilt_deg`` (45 deg): the numbers of the stack's own fall rule, ``config/runtime.toml
  [fall]``, judged here on ground truth; also set when the simulation diverged
  (the robot's state is lost, so no check that a run stayed up may pass).
- **failure**: why the run failed when it was not a fall (``None`` otherwise): MuJoCo's divergence ("Nan, Inf or
  huge value in QACC", after which MuJoCo resets the state and time rewinds), named with its simulated time.
- **distance_m**: horizontal distance between the CoM at the start and at the end.
- **mean_velocity**: ``[vx, vy, yaw_rate]`` of the base in the heading frame, averaged over the walking part of the
  run (the operator commands walking) after its first second.
- **pushes**: each push is survived when the robot has not fallen by the earlier of the next push or 2 s after
  the push ends (and not later than the end of the run).
- **flight_fraction**: share of the ticks (whole run) in which no foot touches the ground (ground-truth contact
  forces of the four foot capsules; 0 when the driver does not report contacts).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from bruce.config import RobotConfig, load_runtime
from bruce.model.stand import stand_com_height
from bruce.sim.push import Push


@dataclass
class Metrics:
    """The outcome of one run (module docstring); :meth:`for_robot` builds it from the configuration."""

    nominal_com_height: float      # m, standing CoM height above the ground
    tilt_deg: float                # deg, a tilt beyond this is a fall
    com_height_fraction: float     # a CoM below this fraction of the nominal height is a fall
    pushes: tuple[Push, ...] = ()
    ground_height: float = 0.0
    fell: bool = False
    t_fell: float | None = None
    max_tilt_deg: float = 0.0
    failure: str | None = None
    _p0: np.ndarray | None = None
    _p_last: np.ndarray | None = None
    _walk_start: float | None = None
    _v_sum: np.ndarray = field(default_factory=lambda: np.zeros(3))
    _v_n: int = 0
    _t_last: float = 0.0
    _n_ticks: int = 0
    _n_flight: int = 0

    @classmethod
    def for_robot(cls, robot: RobotConfig, pushes: tuple[Push, ...] = (), ground_height: float = 0.0) -> "Metrics":
        """Metrics of a run of ``robot``: its standing CoM height, the fall numbers of ``config/runtime.toml``."""
        fall = load_runtime()
        return cls(stand_com_height(robot), fall.tilt_deg, fall.com_height_fraction, tuple(pushes), ground_height)

    def update(self, t: float, p_wcom: np.ndarray, R_wb: np.ndarray, v_wb: np.ndarray, w_bb: np.ndarray,
               walking: bool, contacts: np.ndarray | None = None) -> None:
        """One tick of ground truth: CoM position, base orientation, base velocity (world), base rate (base), and
        optionally the contact state of the foot points (any truthy = touching)."""
        if contacts is not None:
            self._n_ticks += 1
            self._n_flight += int(not contacts.any()) if isinstance(contacts, np.ndarray) else int(not np.any(contacts))
        if self._p0 is None:
            self._p0 = p_wcom.copy()
        self._p_last = p_wcom.copy()
        self._t_last = t
        # min/max of the float: np.clip's value (NaN included) without its ~5 us wrapper on a scalar
        tilt = float(np.degrees(np.arccos(min(max(float(R_wb[2, 2]), -1.0), 1.0))))
        self.max_tilt_deg = max(self.max_tilt_deg, tilt)
        h = p_wcom[2] - self.ground_height
        if not self.fell and (h < self.com_height_fraction * self.nominal_com_height or tilt > self.tilt_deg):
            self.fell = True
            self.t_fell = t
        if walking:
            if self._walk_start is None:
                self._walk_start = t
            if t >= self._walk_start + 1.0:
                yaw = np.arctan2(R_wb[1, 0], R_wb[0, 0])
                c, s = np.cos(yaw), np.sin(yaw)
                vh = np.array([c * v_wb[0] + s * v_wb[1], -s * v_wb[0] + c * v_wb[1], (R_wb @ w_bb)[2]])
                self._v_sum += vh
                self._v_n += 1
        else:
            self._walk_start = None if self._v_n == 0 else self._walk_start

    def diverge(self, t: float, reason: str) -> None:
        """The simulation diverged at ``t`` [s]: a failed run with ``reason`` (idempotent: the first one counts)."""
        if self.failure is None:
            self.failure = reason
            if not self.fell:
                self.fell = True
                self.t_fell = t

    def summary(self) -> dict:
        dist = 0.0 if self._p0 is None else float(np.linalg.norm((self._p_last - self._p0)[:2]))
        mean_v = (self._v_sum / self._v_n).tolist() if self._v_n else [0.0, 0.0, 0.0]
        pushes = []
        for i, p in enumerate(self.pushes):
            nxt = self.pushes[i + 1].t if i + 1 < len(self.pushes) else float("inf")
            judge = min(nxt, p.t + p.duration + 2.0, self._t_last)
            applied = self._t_last >= p.t
            survived = applied and not (self.fell and self.t_fell is not None and self.t_fell <= judge)
            pushes.append({"t": p.t, "force": p.force, "angle": p.angle_deg, "duration": p.duration,
                           "body": p.body, "applied": applied, "survived": bool(survived)})
        return {"fell": self.fell, "t_fell": self.t_fell, "failure": self.failure, "distance_m": dist,
                "mean_velocity": mean_v, "max_tilt_deg": self.max_tilt_deg, "pushes": pushes,
                "flight_fraction": self._n_flight / self._n_ticks if self._n_ticks else 0.0}
