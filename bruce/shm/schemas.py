"""The stack's blackboard segments, declared in one place: one small table of fields per segment.

Each :class:`Field` has a numpy type, a shape, a unit and a doc; fields of operator-writable segments (``user``)
also carry the range that ``bruce shm set``, ``bruce teleop``, the zenoh bridge and scripts all check through
:func:`validate_update` / :func:`validate_user_update`. A segment's name on the blackboard is its schema's name
(``/bruce.<robot>.<name>``). Frames, units and names follow the conventions of :mod:`bruce` (SI, world z up,
right leg first, joint order hip yaw, hip roll, hip pitch, knee, ankle; joint space = DH angles).

To add a field: append a ``F(...)`` line to the table and bump the schema's ``version`` (readers built against
the old table then fail to attach with a clear SchemaMismatch instead of misreading the record).

Common fields: ``tick`` is the lockstep tick the record belongs to (-1 when running in real time), ``t_ns`` the time
(ns, monotonic or simulated) of the data it holds. The segment header separately stamps every write.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntEnum

from bruce.enums import CommandMode, Gait, Phase, ProcState, Source, UserMode, WalkMode
from functools import cached_property
from typing import Any, Mapping, cast

import numpy as np

from bruce.errors import UserError
from bruce.shm.errors import NotWritable, ShmError
from bruce.shm.layout import record_fields

N_JOINTS = 10  # 5 per leg, right leg first (a shape, not a robot parameter: the DH chain of the package)
N_PROC_SLOTS = 8  # supervisor: processes tracked
HISTORY = 64      # records kept in each stack segment's history ring (128 ms at 500 Hz): a recorder or bridge that
                  # wakes late drains what it missed (Segment.read_since) instead of losing it


@dataclass(frozen=True)
class Field:
    """One field of a record: numpy type, shape, unit, doc; ``lo``/``hi``/``enum`` for operator-settable fields."""

    name: str
    type: str
    shape: tuple[int, ...] = ()
    unit: str = ""
    doc: str = ""
    lo: float | None = None
    hi: float | None = None
    enum: type[IntEnum] | None = None
    fixed: bool = False

    @property
    def settable(self) -> bool:
        """Whether an operator may set it: it has a range or an enum, is scalar, and is not marked ``fixed``."""
        ranged = self.enum is not None or (self.lo is not None and self.hi is not None)
        return ranged and not self.fixed and self.shape == ()

    def range_text(self) -> str:
        if self.enum is not None:
            return "|".join(f"{m.name.lower()}({m.value})" for m in self.enum)
        if self.lo is not None and self.hi is not None:
            return f"[{self.lo:g}, {self.hi:g}]"
        return ""


def F(name: str, type: str, shape: tuple[int, ...] | int = (), unit: str = "", doc: str = "",
      lo: float | None = None, hi: float | None = None, enum: type[IntEnum] | None = None,
      fixed: bool = False) -> Field:
    """Shorthand for a :class:`Field` (``shape`` may be an int; ``fixed``: never operator-settable)."""
    return Field(name, type, (shape,) if isinstance(shape, int) else tuple(shape), unit, doc, lo, hi, enum, fixed)


@dataclass(frozen=True)
class Schema:
    """A segment's record type. ``dtype`` is the aligned numpy structured dtype of ``fields`` in order."""

    name: str
    version: int
    writer: str
    doc: str
    fields: tuple[Field, ...]
    operator_writable: bool = False
    defaults: Mapping[str, Any] = field(default_factory=dict)
    history: int = HISTORY

    @cached_property
    def dtype(self) -> np.dtype:
        return np.dtype([(f.name, f.type, f.shape) for f in self.fields], align=True)

    @cached_property
    def by_name(self) -> dict[str, Field]:
        return {f.name: f for f in self.fields}

    def field(self, name: str) -> Field:
        try:
            return self.by_name[name]
        except KeyError:
            raise ShmError(f"segment {self.name!r} has no field {name!r} (fields: "
                           f"{', '.join(self.by_name)})") from None

    def zeros(self) -> np.void:
        """A fresh record: zeros, then this schema's ``defaults``."""
        rec = np.zeros((), self.dtype)
        for k, v in self.defaults.items():
            rec[k] = v
        return cast(np.void, rec[()])  # a structured 0-d array's item (numpy's stubs say ndarray)

    @cached_property
    def checks(self) -> tuple[tuple[str, str, Any], ...]:
        """What :func:`check_record` verifies, per field: ("finite", name, None) for float fields,
        ("enum", name, allowed values) and ("range", name, (lo, hi)) for the fields that declare them."""
        out: list[tuple[str, str, Any]] = []
        for f in self.fields:
            kind = np.dtype(f.type).kind
            if f.enum is not None:
                out.append(("enum", f.name, frozenset(int(m) for m in f.enum)))
            elif f.lo is not None and f.hi is not None:
                out.append(("range", f.name, (float(f.lo), float(f.hi))))
            elif kind == "f":
                out.append(("finite", f.name, None))
        return tuple(out)

    def record(self, **values: Any) -> np.void:
        """A fresh record with the given fields set (others from :meth:`zeros`); unknown names raise ShmError."""
        rec = self.zeros()
        for k, v in values.items():
            self.field(k)
            rec[k] = v
        return rec


def _hdr() -> tuple[Field, Field]:
    return (F("tick", "i8", doc="lockstep tick of this record (-1: real time)"),
            F("t_ns", "i8", unit="ns", doc="time of the data (monotonic or simulated)"))


SENSE = Schema("sense", 1, "driver", "IMU and foot contacts, as sampled.", (
    *_hdr(),
    F("t_sample_ns", "i8", unit="ns", doc="time the IMU sample was taken"),
    F("accel", "f8", 3, "m/s^2", "IMU specific force, IMU frame (= base frame b)"),
    F("gyro", "f8", 3, "rad/s", "IMU angular velocity, IMU frame (= base frame b)"),
    F("contacts", "u1", 4, "bool", "foot switches toe_r, heel_r, toe_l, heel_l (1 = closed)"),
    F("imu_fresh", "u1", doc="1 if accel/gyro are a new sample since the previous record"),
), defaults={"tick": -1})

JOINTS = Schema("joints", 1, "driver", "Measured joints, joint (DH) space and actuator space.", (
    *_hdr(),
    F("t_sample_ns", "i8", unit="ns", doc="time the joint sample was taken"),
    F("q", "f8", N_JOINTS, "rad", "joint (DH) angles, right leg first"),
    F("dq", "f8", N_JOINTS, "rad/s", "joint velocities"),
    F("tau", "f8", N_JOINTS, "N m", "joint torques"),
    F("q_act", "f8", N_JOINTS, "rad", "actuator (motor) angles as read"),
    F("dq_act", "f8", N_JOINTS, "rad/s", "actuator velocities as read"),
    F("tau_act", "f8", N_JOINTS, "N m", "actuator torques as read (from current)"),
    F("temperature", "f4", N_JOINTS, "degC", "actuator temperatures"),
    F("voltage", "f4", unit="V", doc="lowest actuator bus voltage"),
    F("fault", "u2", N_JOINTS, doc="actuator error flags (0 = ok)"),
), defaults={"tick": -1})

COMMAND_JOINTS = Schema("command_joints", 2, "low_level", "Joint command for the driver (joint space).", (
    *_hdr(),
    F("deadline_ns", "i8", unit="ns", doc="the driver damps if this command is not replaced by then"),
    F("mode", "u1", doc="command mode", enum=CommandMode),
    F("tau_ff", "f8", N_JOINTS, "N m", "feed-forward joint torques"),
    F("q_ref", "f8", N_JOINTS, "rad", "joint position references"),
    F("dq_ref", "f8", N_JOINTS, "rad/s", "joint velocity references"),
    F("kp", "f8", N_JOINTS, "N m/rad", "joint stiffness"),
    F("kd", "f8", N_JOINTS, "N m s/rad", "joint damping"),
    F("solver_failures", "i8", doc="whole-body QP solves that failed since start"),
    F("fallback_ticks", "i8", doc="ticks whose command is the safe fallback (solver failure, bad state, safety)"),
    F("saturation_ticks", "i8", doc="ticks with at least one joint torque clamped to its limit"),
    F("safety_stop", "u1", doc="1 once the controller latched damping (tilt or lost contact)"),
), defaults={"tick": -1})

STATE = Schema("state", 3, "estimation", "Estimated floating-base state, CoM, DCM and feet (world frame w).", (
    *_hdr(),
    F("p_wb", "f8", 3, "m", "base position, world"),
    F("R_wb", "f8", (3, 3), "1", "base orientation (columns: base axes in world)"),
    F("v_wb", "f8", 3, "m/s", "base velocity, world"),
    F("w_bb", "f8", 3, "rad/s", "base angular velocity, base frame"),
    F("p_wcom", "f8", 3, "m", "centre of mass, world"),
    F("v_wcom", "f8", 3, "m/s", "CoM velocity, world"),
    F("dcm", "f8", 3, "m", "divergent component of motion, world"),
    F("p_w_foot", "f8", (2, 4, 3), "m", "foot points [leg r,l][toe, heel, mid, ankle][xyz], world"),
    F("v_w_foot", "f8", (2, 4, 3), "m/s", "foot point velocities, same indexing, world"),
    F("R_wf", "f8", (2, 3, 3), "1", "foot orientations [leg r,l], world"),
    F("contact", "u1", 4, "bool", "estimated contacts toe_r, heel_r, toe_l, heel_l"),
    F("phase", "u1", doc="gait phase", enum=Phase),
    F("valid", "u1", doc="1 once the estimator has converged"),
    F("q_model", "f8", 17, "m, 1, rad", "model configuration [p_wb, quat_wb (x,y,z,w), theta (10)] (pinocchio)"),
    F("v_model", "f8", 16, "m/s, rad/s", "model velocity [v_b (base frame), w_bb, thetadot (10, filtered)]"),
    F("omega", "f8", unit="1/s", doc="LIP natural frequency used for the DCM"),
    F("bad_input", "i8", doc="ticks with non-finite sensor input (estimate held)"),
    F("sensor_faults", "u4", doc="bitmask: 1 IMU stale, 2/4/8/16 switch toe_r/heel_r/toe_l/heel_l stuck closed "
      "(bruce.control.sensor_health)"),
    F("imu_lost", "u1", doc="1 when the IMU has been silent so long that the orientation is unknown"),
), defaults={"tick": -1, "R_wb": np.eye(3), "R_wf": np.stack([np.eye(3)] * 2),
             "q_model": np.r_[np.zeros(6), 1.0, np.zeros(10)]})

PLAN = Schema("plan", 4, "high_level", "Gait plan: phase and timing, footholds, swing and CoM references.", (
    *_hdr(),
    F("phase", "u1", doc="planned gait phase", enum=Phase),
    F("stance_leg", "i1", doc="0 right, 1 left, -1 both (double support)"),
    F("step_count", "i8", doc="steps taken since walking started"),
    F("t_in_step", "f8", unit="s", doc="time since the current step started"),
    F("T_step", "f8", unit="s", doc="duration of the current step"),
    F("p_w_stance", "f8", 3, "m", "current stance foot (mid point), world"),
    F("p_w_target", "f8", 3, "m", "planned landing point of the swing foot (mid point), world"),
    F("yaw_target", "f8", unit="rad", doc="planned swing foot yaw, world"),
    F("p_w_swing_ref", "f8", 3, "m", "swing foot position reference, world"),
    F("v_w_swing_ref", "f8", 3, "m/s", "swing foot velocity reference, world"),
    F("a_w_swing_ref", "f8", 3, "m/s^2", "swing foot acceleration reference, world"),
    F("p_wcom_ref", "f8", 3, "m", "CoM position reference, world"),
    F("v_wcom_ref", "f8", 3, "m/s", "CoM velocity reference, world"),
    F("dcm_ref", "f8", 3, "m", "DCM reference, world"),
    F("yaw_ref", "f8", unit="rad", doc="base yaw reference, world"),
    F("a_wcom_ref", "f8", 3, "m/s^2", "CoM feed-forward acceleration reference, world"),
    F("torso_rpy_ref", "f8", 3, "rad", "torso orientation reference as roll, pitch, yaw (Z-Y-X), world"),
    F("foot_pitch_ref", "f8", unit="rad", doc="swing sole pitch reference (0 = level)"),
    F("yaw_rate_target", "f8", unit="rad/s", doc="swing foot yaw rate reference"),
    F("mode", "u1", doc="planner mode", enum=WalkMode),
    F("T_flight", "f8", unit="s", doc="planned flight duration after the current stance"),
    F("qp_failures", "i8", doc="footstep QP solves that failed (last valid plan kept)"),
    F("gait", "u1", doc="active gait id"),
    F("p_w_ankle_ref", "f8", (2, 3), "m", "ankle position reference per leg (right, left), world; used for every "
      "leg the phase does not call stance (both in flight)"),
    F("v_w_ankle_ref", "f8", (2, 3), "m/s", "ankle velocity reference per leg, world"),
    F("a_w_ankle_ref", "f8", (2, 3), "m/s^2", "ankle acceleration reference per leg, world"),
    F("foot_yaw_ref", "f8", 2, "rad", "foot yaw reference per leg, world"),
    F("input_faults", "i8", doc="user records rejected by the validator (non-finite or out of range; the last valid "
      "one was used)"),
), defaults={"tick": -1, "stance_leg": -1})

# Operator command. The ranges are interface sanity bounds (what an operator may ask for); the planner clamps the
# request further to the gait limits of config/gait.toml.
USER = Schema("user", 1, "command", "Operator command: mode, walking velocity, posture offsets, e-stop.", (
    F("t_ns", "i8", unit="ns", doc="time the command was issued"),
    F("source", "u1", doc="who wrote it (set by the writing tool)", enum=Source, fixed=True),
    F("mode", "u1", doc="requested mode", enum=UserMode),
    F("walk", "u1", doc="1 = walk (in stand mode), 0 = stand still", lo=0, hi=1),
    F("vx", "f8", unit="m/s", doc="forward velocity, heading frame", lo=-0.5, hi=0.5),
    F("vy", "f8", unit="m/s", doc="lateral velocity (left +), heading frame", lo=-0.3, hi=0.3),
    F("yaw_rate", "f8", unit="rad/s", doc="yaw rate (counter-clockwise +)", lo=-1.5, hi=1.5),
    F("dz_com", "f8", unit="m", doc="CoM height offset from nominal", lo=-0.10, hi=0.05),
    F("roll", "f8", unit="rad", doc="torso roll offset", lo=-0.3, hi=0.3),
    F("pitch", "f8", unit="rad", doc="torso pitch offset", lo=-0.3, hi=0.3),
    F("yaw", "f8", unit="rad", doc="torso yaw offset", lo=-0.3, hi=0.3),
    F("gait", "u1", doc="gait to switch to (config/gait.toml; default = the launch gait)", enum=Gait),
    F("estop", "u1", doc="1 = software e-stop: damp all joints", lo=0, hi=1),
), operator_writable=True)

SUPERVISOR = Schema("supervisor", 2, "supervisor", f"Health of up to {N_PROC_SLOTS} supervised processes.", (
    F("t_ns", "i8", unit="ns", doc="time of this report"),
    F("n_proc", "u1", doc="slots in use"),
    F("stack_state", "u1", doc="overall state (worst of the processes)", enum=ProcState),
    F("name", "S16", N_PROC_SLOTS, doc="process name per slot"),
    F("pid", "i4", N_PROC_SLOTS, doc="process id per slot"),
    F("state", "u1", N_PROC_SLOTS, doc="process state per slot (ProcState)"),
    F("heartbeat_ns", "i8", N_PROC_SLOTS, "ns", "last heartbeat seen (monotonic)"),
    F("period_p50_us", "f4", N_PROC_SLOTS, "us", "loop period, median over the last window"),
    F("period_p99_us", "f4", N_PROC_SLOTS, "us", "loop period, 99th percentile over the last window"),
    F("overruns", "i8", N_PROC_SLOTS, doc="deadline misses since start"),
    F("fault_code", "i4", N_PROC_SLOTS, doc="0 = no fault"),
    F("fault_text", "S48", N_PROC_SLOTS, doc="last fault, one line"),
    F("damp", "u1", doc="1 = the stack's verdict is damping (latched; bruce.threads.overrun.safe_action): every "
      "actuator path applies it, the hardware driver process too (#19)"),
))

GAINS = Schema("gains", 1, "analysis", "Balance gain monitor (bruce.analysis.monitor), per stance leg.", (
    F("t_ns", "i8", unit="ns", doc="time of the state the gains were computed for"),
    F("valid", "u1", doc="1 if the numbers below are current"),
    F("G", "f8", (2, 4, 2, 10), "per gain", "gain matrices [stance leg r,l][va, wa, ma, oa][row world x, y]"
      "[joint] (units of bruce.analysis.gains)"),
    F("norms", "f8", (2, 4, 3, 3), "per gain", "[stance leg][gain][rows xy, x, y][norm 1, 2, inf]"),
    F("c", "f8", (2, 3), "m", "contact point (stance mid-foot) -> CoM, world, per stance leg"),
    F("singular", "u1", 2, "bool", "1 if Hbar_aa was pseudo-inverted for that stance leg"),
))

MODEL = Schema("model", 1, "estimation", "Rigid-body model terms at the current state (pinocchio, 16 DoF).", (
    *_hdr(),
    F("H", "f8", (16, 16), "kg, kg m, kg m^2", "joint-space mass matrix"),
    F("h", "f8", 16, "N, N m", "C(q, qdot) qdot + G(q)"),
    F("A_G", "f8", (6, 16), "kg m, kg m^2", "centroidal momentum matrix [linear; angular]"),
    F("J_foot", "f8", (2, 4, 3, 16), "m/rad, 1", "foot point Jacobians [leg][toe, heel, mid, ankle], world"),
    F("dJdq_foot", "f8", (2, 4, 3), "m/s^2", "foot point J_dot qdot, world"),
), defaults={"tick": -1})

# Hardware driver health (bruce/hw/process.py writes it; actuator arrays in actuator order, right leg first).
HW_HEALTH = Schema("hw_health", 2, "driver", "Hardware driver state and per-device error counters.", (
    F("t_ns", "i8", unit="ns", doc="time of this report (monotonic)"),
    F("state", "u1", doc="driver state: 0 idle, 1 ramp, 2 hold, 3 run, 4 damped"),
    F("reason", "S64", doc="why the driver is damping (empty while running)"),
    F("cycles", "i8", doc="bus cycles since start"),
    F("overruns", "i8", doc="cycles that missed their period"),
    F("cycle_p50_us", "f4", unit="us", doc="bus cycle duration, median over the last window"),
    F("cycle_p99_us", "f4", unit="us", doc="bus cycle duration, 99th percentile over the last window"),
    F("stale_cycles", "i8", doc="cycles with a stale command (damped)"),
    F("damping_cycles", "i8", doc="cycles spent damping"),
    F("bus_timeouts", "i8", doc="bus cycles with at least one motor silent after the retries"),
    F("bus_retries", "i8", doc="bulk retries"),
    F("checksum_errors", "i8", doc="replies with a bad checksum"),
    F("garbage_bytes", "i8", doc="bytes skipped while resynchronising"),
    F("rejected_replies", "i8", doc="checksum-valid replies rejected: wrong length/ID, duplicate, ERR bit 7 clear"),
    F("motor_timeouts", "i8", N_JOINTS, doc="per actuator: cycles without a reply"),
    F("motor_retries", "i8", N_JOINTS, doc="per actuator: re-asks"),
    F("motor_errors", "i8", N_JOINTS, doc="per actuator: replies carrying any error/warning bit"),
    F("motor_last_err", "u1", N_JOINTS, doc="per actuator: last ERR byte (0x80 = ok, 0 = never heard)"),
    F("imu_frames", "i8", doc="valid IMU frames"),
    F("imu_bad_frames", "i8", doc="IMU frame candidates rejected"),
    F("imu_garbage_bytes", "i8", doc="IMU bytes skipped"),
    F("imu_stale_cycles", "i8", doc="cycles whose IMU sample was stale"),
    F("imu_age_ms", "f4", unit="ms", doc="age of the newest IMU sample"),
    F("torque_scale", "f4", unit="1", doc="factor on the torque limits now (bring-up scale x derating; 1 = full)"),
    F("bringup", "u1", doc="1 = bring-up mode (torque limits scaled down, robot on a stand)"),
    F("power_state", "u1", doc="0 ok, 1 derated (hot or low bus voltage), 2 damped (beyond the damping threshold)"),
    F("temp_max", "f4", unit="degC", doc="hottest actuator winding (NaN: not read yet)"),
    F("volt_min", "f4", unit="V", doc="lowest actuator bus voltage (NaN: not read yet)"),
    F("power_reason", "S64", doc="why derated or damped (empty while ok)"),
))

# The e-stop latch (bruce/shm/estop.py): its own segment, written for an instant by whichever local tool triggers or
# resets it (never held by one writer), read by the drivers' command path. Not operator-settable through `shm set`.
ESTOP = Schema("estop", 1, "any local tool", "E-stop latch: damp every joint until a deliberate local reset.", (
    F("t_ns", "i8", unit="ns", doc="when it was last triggered or reset (monotonic)"),
    F("latched", "u1", doc="1 = e-stop active (joints damped); 0 = released by `bruce shm estop --reset`"),
    F("source", "u1", doc="tool that last changed it", enum=Source),
    F("pid", "i4", doc="process that last changed it"),
    F("count", "i8", doc="times it was triggered since the segment was created"),
    F("reason", "S48", doc="why, one line"),
))

# The arms (issue 25): six Dynamixel servos, right arm first, per arm shoulder pitch, shoulder roll, elbow (DXL IDs
# 11-13 right, 14-16 left); angles in the arm joint convention of bruce/model/arms.py (= the vendor URDF's).
N_ARM_JOINTS = 6
ARM_JOINTS = ("r_shoulder_pitch", "r_shoulder_roll", "r_elbow", "l_shoulder_pitch", "l_shoulder_roll", "l_elbow")

ARMS = Schema("arms", 1, "driver", "Measured arm joints (Dynamixel servos, position mode), right arm first.", (
    *_hdr(),
    F("q", "f8", N_ARM_JOINTS, "rad", "joint angles: r shoulder pitch, r shoulder roll, r elbow, then the left arm"),
    F("dq", "f8", N_ARM_JOINTS, "rad/s", "joint velocities"),
    F("current", "f8", N_ARM_JOINTS, "A", "motor currents"),
    F("tau", "f8", N_ARM_JOINTS, "N m", "joint torques (from the current)"),
    F("q_goal", "f8", N_ARM_JOINTS, "rad", "goal positions the servos track now (clamped into the joint limits)"),
    F("torque_on", "u1", doc="1 while the servos hold their goals"),
), defaults={"tick": -1})

# Operator arm goals: one scalar per joint so that `bruce shm set arms_command r_elbow=0.8 active=1` works; the
# ranges are interface bounds, the servos clamp further into the joint limits (config/robot.toml [arms]).
ARMS_COMMAND = Schema("arms_command", 1, "command", "Operator arm goals; active 0 = hold the configured posture.", (
    F("t_ns", "i8", unit="ns", doc="time the command was issued"),
    F("source", "u1", doc="who wrote it (set by the writing tool)", enum=Source, fixed=True),
    F("active", "u1", doc="1 = track the goals below; 0 = hold the configured posture (robot.toml arms.hold)",
      lo=0, hi=1),
    *(F(n, "f8", unit="rad", doc=f"goal position of {n.replace('_', ' ')}", lo=-math.pi, hi=math.pi)
      for n in ARM_JOINTS),
), operator_writable=True)

SCHEMAS: dict[str, Schema] = {s.name: s for s in (SENSE, JOINTS, COMMAND_JOINTS, STATE, PLAN, USER, SUPERVISOR,
                                                  GAINS, MODEL, HW_HEALTH, ESTOP, ARMS, ARMS_COMMAND)}


def get_schema(name: str) -> Schema:
    """The schema registered for segment ``name``; ShmError naming the known ones otherwise."""
    try:
        return SCHEMAS[name]
    except KeyError:
        raise ShmError(f"no schema for segment {name!r} (known: {', '.join(SCHEMAS)})") from None


def _field_problem(schema: Schema, kind: str, name: str, arg: Any, v: Any) -> str:
    if kind == "finite":
        if not np.isfinite(v).all():
            return f"{schema.name}.{name}: not finite ({np.ravel(v).tolist()})"[:120]
    elif kind == "enum":
        if np.ndim(v) == 0:
            if int(v) not in arg:
                return f"{schema.name}.{name}: {int(v)} is not a valid value"
        elif not all(int(x) in arg for x in np.ravel(v)):
            return f"{schema.name}.{name}: not a valid value ({np.ravel(v).tolist()})"[:120]
    else:
        lo, hi = arg
        x = float(v)
        if not lo <= x <= hi:  # False for NaN
            return f"{schema.name}.{name}: {x!r} is out of range [{lo:g}, {hi:g}]"
    return ""


def check_record(schema: Schema, rec: Any) -> str:
    """The first reason ``rec`` is not a valid record of ``schema`` ("" if it is): a float field not finite
    (``np.clip`` passes NaN, so consumers must check, not only clip), an enum field outside its enum, or a ranged
    field (the operator fields) outside its range (a NaN fails every range). One line, naming the field."""
    for kind, name, arg in schema.checks:
        err = _field_problem(schema, kind, name, arg, rec[name])
        if err:
            return err
    return ""


class RecordGuard:
    """A consumer's check of one input: a valid record passes unchanged; an invalid one is rejected (counted in
    :attr:`faults`, reason in :attr:`last_error`) and the last valid record is used instead (the schema's fresh
    record until one arrives: for ``user`` that is damping)."""

    def __init__(self, schema: Schema) -> None:
        self.schema = schema
        self.last = schema.zeros()
        self.faults = 0
        self.last_error = ""
        # the bytes of the checked fields: the verdict of check_record is a function of them alone, so a record whose
        # checked bytes are those of the last valid one is valid without the per-field checks (~30 us for ``user``,
        # re-sent every tick with a new stamp and the same command)
        fields = record_fields(schema.dtype)
        self._checked = np.concatenate([np.arange(fields[n][1], fields[n][1] + fields[n][0].itemsize)
                                        for _, n, _ in schema.checks] or [np.zeros(0, int)])
        self._valid_key: bytes | None = None

    def accept(self, rec: np.void) -> np.void:
        key = np.frombuffer(rec, np.uint8)[self._checked].tobytes() \
            if isinstance(rec, np.void) and rec.dtype == self.schema.dtype else None
        if key is None or key != self._valid_key:
            err = check_record(self.schema, rec)
            if err:
                self.faults += 1
                self.last_error = err
                return self.last
            self._valid_key = key
        self.last = cast(np.void, np.array(rec, dtype=self.schema.dtype)[()])  # a copy: the caller may reuse it
        return rec


def sanitize_record(schema: Schema, rec: np.void) -> tuple[np.void, list[str]]:
    """``rec`` with every invalid field reset to the schema's fresh value, and the names of the fields reset (for a
    read-modify-write such as ``bruce shm set``, which must never carry an invalid field forward)."""
    out = np.array(rec, dtype=schema.dtype)
    fresh = schema.zeros()
    bad = []
    for kind, name, arg in schema.checks:
        if _field_problem(schema, kind, name, arg, out[name]):
            out[name] = fresh[name]
            bad.append(name)
    return cast(np.void, out[()]), bad


def _parse_value(schema: Schema, f: Field, value: Any) -> float | int:
    """One operator value: numbers or numeric strings; enum names for enum fields; checked finite and in range."""
    label = f"{schema.name}.{f.name}"
    if f.enum is not None:
        if isinstance(value, str) and not value.strip().lstrip("+-").isdigit():
            try:
                return int(f.enum[value.strip().upper()])
            except KeyError:
                raise UserError(f"{label}: {value!r} is not one of {f.range_text()}") from None
        try:
            num = float(value)
        except (TypeError, ValueError):
            raise UserError(f"{label}: expected one of {f.range_text()}, got {value!r}") from None
        if not num.is_integer() or int(num) not in {m.value for m in f.enum}:
            raise UserError(f"{label}: {value!r} is not one of {f.range_text()}")
        return int(num)
    if isinstance(value, bool):
        value = int(value)
    try:
        num = float(value)
    except (TypeError, ValueError):
        raise UserError(f"{label}: expected a number, got {value!r}") from None
    if not math.isfinite(num):
        raise UserError(f"{label}: must be finite, got {value!r}")
    assert f.lo is not None and f.hi is not None
    if not f.lo <= num <= f.hi:
        raise UserError(f"{label}: {num:g} {f.unit} is out of range {f.range_text()}".replace("  ", " "))
    if np.dtype(f.type).kind in "iu":
        if not num.is_integer():
            raise UserError(f"{label}: expected an integer, got {value!r}")
        return int(num)
    return num


def validate_update(schema: Schema, fields: Mapping[str, Any], base: np.void | None = None) -> np.void:
    """Check an operator update of an operator-writable segment and return the new record (nothing is written).

    ``fields``: field name -> value (number, numeric string, or enum name). ``base``: the current record (default:
    the schema's fresh record). Raises UserError (NotWritable for a segment or field that an operator may not
    set) on the first bad entry; on error the caller must write nothing.
    """
    if not schema.operator_writable:
        raise NotWritable(f"segment {schema.name!r} is not operator-writable (only: "
                          f"{', '.join(s.name for s in SCHEMAS.values() if s.operator_writable)})")
    if not fields:
        raise UserError(f"{schema.name}: no field to set")
    rec = np.array(schema.zeros() if base is None else sanitize_record(schema, base)[0], dtype=schema.dtype)
    for name, value in fields.items():
        if name not in schema.by_name:
            settable = ", ".join(f.name for f in schema.fields if f.settable)
            raise NotWritable(f"segment {schema.name!r} has no field {name!r} (settable: {settable})")
        f = schema.by_name[name]
        if not f.settable:
            raise NotWritable(f"{schema.name}.{name} is not operator-settable")
        rec[name] = _parse_value(schema, f, value)
    err = check_record(schema, rec[()])
    if err:  # a field no operator sets (e.g. `source`) is invalid: never write such a record
        raise UserError(f"{schema.name}: the record would be invalid ({err})")
    return cast(np.void, rec[()])


def validate_user_update(fields: Mapping[str, Any], base: np.void | None = None) -> np.void:
    """:func:`validate_update` for the ``user`` segment (used by ``bruce shm set``, teleop, bridges, scripts)."""
    return validate_update(USER, fields, base)
