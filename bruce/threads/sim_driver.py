"""The simulator process: the MuJoCo driver (:mod:`bruce.sim.driver`) as the clock of the stack.

Each tick it interprets the latest ``command_joints`` with the one command interpretation of every driver
(:mod:`bruce.control.joint_command`: freshness from the blackboard's write time on the receiver's clock, stale ->
damping, as the real driver does), advances the physics one control period and publishes ``joints`` and ``sense``.
When it runs a scenario it is also the scenario's operator: it writes ``user`` from the scenario's command schedule
before ``sense``, so every process sees the command of the same tick (deterministic lockstep). Ground truth feeds the outcome :class:`~bruce.sim.metrics.Metrics`
and a trajectory log for plots (it also reads ``state`` and ``plan``, for the log only).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Mapping

import numpy as np

from bruce.config import RobotConfig
from bruce.control.arm_swing import ArmSafety, ArmSwing, goals_from_command, load_arm_behaviour
from bruce.control.gaits import gait_id
from bruce.enums import Source, UserMode
from bruce.model.structure import CONTACT_POINTS
from bruce.shm.schemas import ARMS, JOINTS, SENSE, USER
from bruce.sim.driver import MujocoDriver
from bruce.sim.metrics import Metrics
from bruce.sim.realism import load_realism
from bruce.sim.scenario import Scenario
from bruce.sim.settings import SimSettings
from bruce.threads.component import Component


@dataclass
class TrajectoryLog:
    """Per-tick samples for plots and summaries (ground truth unless named ``_est``/``_plan``)."""

    t: list = field(default_factory=list)
    com: list = field(default_factory=list)
    dcm_est: list = field(default_factory=list)
    feet: list = field(default_factory=list)          # (2, 3) mid-foot sites
    contact: list = field(default_factory=list)       # (2,) any switch closed per foot
    stance_plan: list = field(default_factory=list)   # -1 double, 0 right, 1 left
    T_step_plan: list = field(default_factory=list)
    steps_plan: list = field(default_factory=list)
    mode_plan: list = field(default_factory=list)
    damping: list = field(default_factory=list)
    sensor_faults: list = field(default_factory=list)
    qpos: list = field(default_factory=list)          # MuJoCo configuration, for offscreen video after the run

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


def seesaw_profile(p: dict, t: float) -> float:
    """Seesaw tilt target [rad] at time ``t``: ``amp_deg`` sin(2 pi ``freq_hz`` (t - ``t0``)) from ``t0`` [s], the
    amplitude ramped in over ``ramp`` [s] (scenario ``extra["seesaw"]``)."""
    t0, ramp = float(p.get("t0", 1.0)), float(p.get("ramp", 1.0))
    if t < t0:
        return 0.0
    s = min((t - t0) / ramp, 1.0) if ramp > 0 else 1.0
    return float(np.deg2rad(p["amp_deg"]) * s * np.sin(2.0 * np.pi * float(p["freq_hz"]) * (t - t0)))


def _field_views(rec: np.void) -> dict[str, np.ndarray]:
    """Views of every field of a record made by :meth:`bruce.shm.schemas.Schema.zeros` (a 0-d array's item)."""
    base = rec.base
    assert isinstance(base, np.ndarray) and base.shape == () and base.dtype == rec.dtype
    return {n: base[n] for n in rec.dtype.names}


class SimDriverComponent(Component):
    """The MuJoCo driver as a component (the driver contract, shared with
    :class:`bruce.hw.driver_component.HardwareDriverComponent` and :class:`bruce.threads.hil_driver.HilDriverComponent`):

    - ``start() -> records`` of tick 0; ``t`` the simulated time [s]; the component is the stack's clock
      (``trigger = None``);
    - ``step(tick, t, inputs, written_ns=..., now_ns=..., force_damping=False)``: ``inputs`` the records of
      :attr:`inputs`; ``written_ns[name]`` the time the **blackboard layer** recorded when that record was written
      (lockstep/inline: the tick time [ns] the runner passed to the write; real time: the segment header's monotonic
      write time) and ``now_ns`` the receiver's clock on the same time base (lockstep/inline: this tick's time
      ``round(t * 1e9)``; real time: ``time.monotonic_ns()``); ``force_damping`` the supervisor verdict / latched
      e-stop. Both times are required: a stamp inside the record (``t_ns``, ``deadline_ns``) is never used;
    - ``safe_outputs(tick, t)``: nothing (a driver publishes measurements, never commands).
    """

    name = "driver"
    inputs = ("command_joints", "state", "plan")
    outputs = ("joints", "sense", "user")
    trigger = None

    def __init__(self, robot: RobotConfig, settings: SimSettings, scenario: Scenario | None,
                 log_every: int = 5) -> None:
        self.robot = robot
        self.settings = settings
        self.scenario = scenario
        self.rate_hz = float(round(1.0 / settings.control_dt))   # its loop's rate: the physics' control rate [Hz]
        self.drv = MujocoDriver(robot, settings, terrain=scenario.terrain if scenario else "flat",
                                pushes=scenario.pushes if scenario else (),   # extra["realism"]: bruce sim --realism
                                realism=load_realism(switch=scenario.extra.get("realism") if scenario else None))
        if scenario is None:
            self.outputs = ("joints", "sense")
        self.joints = JOINTS.zeros()
        self.sense = SENSE.zeros()
        self.user = USER.zeros()
        self._jf, self._sf, self._uf = (_field_views(r) for r in (self.joints, self.sense, self.user))
        self._cmd_t: float | None = None
        self._cmd = None
        self.arms = ARMS.zeros()
        self.arm_tracking_max = 0.0   # max |q - q_goal| of any arm joint over the published ticks [rad]
        self.arm_swing: ArmSwing | None = None
        if self.drv.arms is not None:   # arm bodies (issue 25): their state is published; goals from the
            self.outputs = (*self.outputs, "arms")   # `arms_command` record when one is among the inputs
            beh = load_arm_behaviour()   # + the swing from the plan, the safe state on the verdict (config/arms.toml)
            self.arm_swing = ArmSwing(beh.swing, self.drv.arms.arms)
            self.arm_safety = ArmSafety(beh.safe_torque_off)
        self.metrics = Metrics.for_robot(robot, scenario.pushes if scenario else (), self.drv.ground_height)
        self.log = TrajectoryLog()
        self.log_every = max(1, int(log_every))
        self._mid_sites = [self.drv.data.site(f"mid_{leg}") for leg in "rl"]
        self.damping_events: list[float] = []
        self._was_damping = True
        # a scenario that switches gaits names them in the user segment; otherwise 0 = the stack's launch gait
        self._gait_switching = scenario is not None and len({c.gait for c in scenario.commands}) > 1
        self._imu_last: tuple | None = None
        self.controller_counters: dict[str, int] = {}
        self._point_index = {"toe_r": 0, "heel_r": 1, "toe_l": 2, "heel_l": 3}

    @property
    def t(self) -> float:
        return self.drv.t

    def _publish(self, tick: int) -> dict[str, np.void]:
        d = self.drv
        t_ns = int(round(d.t * 1e9))
        q, dq, tau = d.read_joints()
        acc, gyr, con = d.read_sense()
        t_imu, fresh = t_ns, 1
        for f in (self.scenario.sensor_faults if self.scenario else ()):
            if f.t <= d.t < f.t + f.duration:
                if f.kind == "imu_stop" and self._imu_last is not None:
                    acc, gyr, t_imu = self._imu_last
                    fresh = 0
                elif f.kind == "switch_stuck":
                    con = con.copy()
                    con[self._point_index[f.target]] = True
        if fresh:
            self._imu_last = (acc, gyr, t_ns)
        # through views of the records' fields, made once (the records live as long as the component): the same
        # values in the same fields as the record assignments, several times cheaper each (#22)
        j, s = self._jf, self._sf
        j["tick"][()], j["t_ns"][()], j["t_sample_ns"][()] = tick, t_ns, t_ns
        j["q"][...], j["dq"][...], j["tau"][...] = q, dq, tau
        s["tick"][()], s["t_ns"][()], s["t_sample_ns"][()] = tick, t_ns, t_imu
        s["accel"][...], s["gyro"][...], s["contacts"][...], s["imu_fresh"][()] = acc, gyr, con, fresh
        out = {"joints": self.joints, "sense": self.sense}
        if d.arms is not None:
            a = self.arms
            a["tick"], a["t_ns"], a["torque_on"] = tick, t_ns, int(d.arms.torque_on)
            a["q"], a["dq"], a["current"], a["tau"] = d.arms.read(d.data)
            a["q_goal"] = d.arms.goal
            out["arms"] = a
            if d.arms.torque_on:   # limp after the verdict: nothing to track
                self.arm_tracking_max = max(self.arm_tracking_max, float(np.abs(a["q"] - a["q_goal"]).max()))
        if self.scenario is not None:
            c = self._command_at(d.t)
            u = self._uf
            u["t_ns"][()], u["source"][()], u["mode"][()] = t_ns, int(Source.SCRIPT), int(UserMode.STAND)
            u["walk"][()], u["vx"][()], u["vy"][()], u["yaw_rate"][()] = int(c.walk), c.vx, c.vy, c.yaw_rate
            u["gait"][()] = gait_id(c.gait) if self._gait_switching else 0
            out["user"] = self.user
        return out

    def _command_at(self, t: float):
        """The scenario's command at ``t`` [s], kept for the last ``t`` (the step and the publication of a tick
        ask it at the same time)."""
        if t != self._cmd_t:
            self._cmd_t, self._cmd = t, self.scenario.command_at(t)
        return self._cmd

    def start(self) -> dict[str, np.void]:
        """The records of tick 0 (before any command)."""
        return self._publish(0)

    def step(self, tick: int, t: float, inputs: Mapping[str, np.void], *, written_ns: Mapping[str, int],
             now_ns: int, force_damping: bool = False) -> dict[str, np.void]:
        """Apply the command computed for tick ``tick - 1`` (interpreted at ``now_ns``, see the class docstring),
        advance one control period, publish tick ``tick``."""
        cmd = inputs.get("command_joints")
        d = self.drv
        d.command(cmd, 0 if cmd is None else int(written_ns["command_joints"]), int(now_ns), force_damping)
        if cmd is not None:
            self.controller_counters = {k: int(cmd[k]) for k in ("solver_failures", "fallback_ticks",
                                                                  "saturation_ticks", "safety_stop")}
            # records the driver refused (non-finite, negative gain, bad mode, written in its future): counted
            self.controller_counters["rejected_commands"] = sum(self.command_counters()["rejected"].values())
        pl = inputs.get("plan")
        if pl is not None:
            self.controller_counters["planner_failures"] = int(pl["qp_failures"])
        self._log(tick - 1, inputs)
        tilt = self.scenario.extra.get("seesaw") if self.scenario is not None else None
        if tilt and self.drv.model.nmocap:
            a = seesaw_profile(tilt, d.t)
            d.seesaw_target = a
            d.data.mocap_quat[0] = (np.cos(0.5 * a), 0.0, np.sin(0.5 * a), 0.0)   # pitch about world y
        if d.arms is not None and self.arm_swing is not None:   # arm_swing: set whenever there are arm servos
            sw = self.arm_swing.step(inputs.get("plan"), self.settings.control_dt)
            wanted = goals_from_command(inputs.get("arms_command"), d.arms.arms.hold) + sw
            self.arm_safety.update(force_damping, d.data.qpos[d.arms.qadr])   # the verdict: safe state, latched
            d.arms.set_goal(self.arm_safety.goals(wanted))
            d.arms.torque_on = self.arm_safety.torque_on
        d.step()
        damping = d.damping_since is not None
        if damping and not self._was_damping:
            self.damping_events.append(float(d.damping_since))
        self._was_damping = damping
        p, R = d.base_pose()
        v, w = d.base_twist()
        walking = self.scenario is not None and self._command_at(d.t).walk
        self.metrics.update(d.t, d.com(), R, v, w, walking, contacts=d.contact_forces() > 0.0)
        if d.diverged is not None:
            self.metrics.diverge(*d.diverged)
        return self._publish(tick)

    def arms_summary(self) -> dict[str, float] | None:
        """The run's arm servos for the run summary (None with lumped arms): ``max_tracking_error_rad``, ``swing``
        (config/arms.toml [swing] enabled), ``swing_max_rad`` (largest swing offset), ``safe`` (the safe state was
        entered)."""
        if self.drv.arms is None or self.arm_swing is None:
            return None
        return {"max_tracking_error_rad": self.arm_tracking_max, "swing": self.arm_swing.p.enabled,
                "swing_max_rad": self.arm_swing.max_abs, "safe": self.arm_safety.safe}

    def command_counters(self) -> dict[str, object]:
        """What the command interpretation saw (received, accepted, rejected per cause, stale/damping cycles)."""
        return self.drv.commands.counters.as_dict()

    def _log(self, tick: int, inputs: Mapping[str, np.void]) -> None:
        if tick % self.log_every:
            return
        L, d = self.log, self.drv
        st, pl = inputs.get("state"), inputs.get("plan")
        L.t.append(d.t)
        L.com.append(d.com())
        L.feet.append(np.array([s.xpos.copy() for s in self._mid_sites]))
        con = d.contact_forces() > 0.0
        L.contact.append(np.array([con[0] or con[1], con[2] or con[3]]))
        L.dcm_est.append(st["dcm"].copy() if st is not None else np.full(3, np.nan))
        L.stance_plan.append(int(pl["stance_leg"]) if pl is not None else -1)
        L.T_step_plan.append(float(pl["T_step"]) if pl is not None else 0.0)
        L.steps_plan.append(int(pl["step_count"]) if pl is not None else 0)
        L.mode_plan.append(int(pl["mode"]) if pl is not None else 0)
        L.damping.append(d.damping_since is not None)
        L.sensor_faults.append(int(st["sensor_faults"]) if st is not None else 0)
        L.qpos.append(d.data.qpos.copy())


__all__ = ["SimDriverComponent", "TrajectoryLog", "CONTACT_POINTS"]
