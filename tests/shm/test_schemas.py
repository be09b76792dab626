"""The segment schemas of the stack and the shared operator-update validation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bruce.control.gaits import gait_id

from bruce.errors import UserError
from bruce.shm import NotWritable, ShmError
from bruce.shm import layout as L
from bruce.shm import schemas as S


def test_the_stack_segments_are_declared():
    for name in ("sense", "joints", "command_joints", "state", "plan", "user", "supervisor", "gains"):
        assert S.get_schema(name).name == name
    with pytest.raises(ShmError, match="known: sense"):
        S.get_schema("nope")


@pytest.mark.parametrize("schema", list(S.SCHEMAS.values()), ids=list(S.SCHEMAS))
def test_schema_is_well_formed(schema):
    dt = schema.dtype
    assert dt.isalignedstruct and dt.names == tuple(f.name for f in schema.fields)
    assert L.dtype_from_text(L.dtype_text(dt)) == dt  # the header's self-description round-trips
    for f in schema.fields:
        assert f.doc, f"{schema.name}.{f.name} has no doc"
        kind = np.dtype(f.type).kind
        if kind == "f":
            assert f.unit, f"{schema.name}.{f.name} (a float) has no unit"
        if f.name.endswith("_ns"):
            assert f.unit == "ns"
    zero = schema.zeros()
    assert zero.dtype == dt
    for k, v in schema.defaults.items():
        assert np.array_equal(zero[k], v)


def test_safe_defaults():
    assert int(S.COMMAND_JOINTS.zeros()["mode"]) == S.CommandMode.DAMPING  # zero/stale command = damping
    assert int(S.USER.zeros()["mode"]) == S.UserMode.DAMPING and int(S.USER.zeros()["walk"]) == 0
    assert np.array_equal(S.STATE.zeros()["R_wb"], np.eye(3))
    assert S.MODEL.dtype.itemsize < 8192  # the 8 KB benchmark size covers the model segment


def test_only_user_is_operator_writable_and_its_ranges_hold_the_defaults():
    assert [s.name for s in S.SCHEMAS.values() if s.operator_writable] == ["user", "arms_command"]  # #25: arm goals
    zero = S.USER.zeros()
    settable = [f for f in S.USER.fields if f.settable]
    assert {f.name for f in settable} >= {"mode", "walk", "vx", "vy", "yaw_rate", "dz_com", "roll", "pitch", "yaw",
                                          "gait", "estop"}
    for f in settable:
        if f.enum is None:
            assert f.lo < f.hi and f.lo <= float(zero[f.name]) <= f.hi, f.name


def test_validate_user_update_builds_the_record():
    base = S.USER.record(vy=0.1, gait=2)
    rec = S.validate_user_update({"vx": "0.25", "mode": "stand", "walk": 1, "yaw_rate": -0.5}, base)
    assert rec.dtype == S.USER.dtype
    assert float(rec["vx"]) == 0.25 and int(rec["mode"]) == S.UserMode.STAND and int(rec["walk"]) == 1
    assert float(rec["vy"]) == 0.1 and int(rec["gait"]) == 2  # untouched fields kept from the base
    assert float(base["vx"]) == 0.0  # the base is not modified
    assert int(S.validate_user_update({"mode": 0})["mode"]) == S.UserMode.DAMPING
    assert float(S.validate_user_update({"vx": 0.5})["vx"]) == 0.5  # bounds inclusive
    assert int(S.validate_user_update({"gait": "hop2"})["gait"]) == gait_id("hop2")  # gait by name


@pytest.mark.parametrize("fields,match", [
    ({"vx": math.nan}, "finite"),
    ({"vx": math.inf}, "finite"),
    ({"vx": "-0.51"}, "out of range"),
    ({"dz_com": 1.0}, "out of range"),
    ({"walk": True, "estop": 3}, "out of range"),
    ({"walk": 0.5}, "integer"),
    ({"gait": 1.5}, "not one of"),
    ({"gait": 9}, "not one of"),
    ({"gait": "skate"}, "not one of"),
    ({"mode": "jump"}, "not one of"),
    ({"mode": None}, "expected one of"),
    ({"vx": None}, "expected a number"),
    ({"vx": [0.1]}, "expected a number"),
    ({"t_ns": 1}, "not operator-settable"),
    ({"wat": 1}, "no field"),
    ({}, "no field to set"),
])
def test_validate_user_update_rejects(fields, match):
    with pytest.raises(UserError, match=match):
        S.validate_user_update(fields)


def test_validate_update_refuses_other_segments():
    with pytest.raises(NotWritable, match="not operator-writable"):
        S.validate_update(S.SENSE, {"accel": 1})


def test_record_helper_checks_field_names():
    rec = S.SENSE.record(accel=[1, 2, 3], imu_fresh=1)
    assert list(rec["accel"]) == [1, 2, 3] and int(rec["tick"]) == -1
    with pytest.raises(ShmError, match="no field"):
        S.SENSE.record(acc=[1, 2, 3])


# ------------------------------------------------------------------------------------------- issue 19: validators
def test_every_fresh_record_is_valid():
    from bruce.shm.schemas import SCHEMAS, check_record

    for s in SCHEMAS.values():
        assert check_record(s, s.zeros()) == "", s.name


@pytest.mark.parametrize("schema,field,value,match", [
    ("user", "pitch", float("nan"), "user.pitch"),      # np.clip passes NaN: a range check must not
    ("user", "vx", float("inf"), "user.vx"),
    ("user", "yaw_rate", 9.0, "out of range"),
    ("user", "mode", 7, "not a valid value"),
    ("user", "gait", 200, "not a valid value"),
    ("command_joints", "tau_ff", float("nan"), "not finite"),
    ("command_joints", "mode", 9, "not a valid value"),
    ("state", "R_wb", float("inf"), "not finite"),
    ("plan", "phase", 8, "not a valid value"),
    ("joints", "temperature", float("nan"), "not finite"),  # float32 fields too
])
def test_check_record_names_the_first_invalid_field(schema, field, value, match):
    from bruce.shm.schemas import SCHEMAS, check_record

    s = SCHEMAS[schema]
    rec = s.zeros()
    if rec[field].ndim:
        rec[field].flat[-1] = value
    else:
        rec[field] = value
    err = check_record(s, rec)
    assert match in err and field in err and "\n" not in err


def test_record_guard_keeps_the_last_valid_record_and_counts():
    from bruce.shm.schemas import USER, RecordGuard

    g = RecordGuard(USER)
    ok = USER.record(mode=1, vx=0.2)
    assert g.accept(ok) is ok and g.faults == 0
    bad = USER.record(mode=1, vx=0.3)
    bad["pitch"] = np.nan
    got = g.accept(bad)
    assert float(got["vx"]) == 0.2 and float(got["pitch"]) == 0.0 and g.faults == 1 and "pitch" in g.last_error
    g2 = RecordGuard(USER)
    assert int(g2.accept(bad)["mode"]) == 0  # nothing valid yet: the fresh record (damping)


def test_validate_update_never_keeps_an_invalid_base_field():
    from bruce.shm.schemas import USER, check_record, sanitize_record, validate_user_update

    base = USER.record(mode=1, vx=0.1)
    base["pitch"] = np.nan
    base["mode"] = 99
    clean, bad = sanitize_record(USER, base)
    assert bad == ["mode", "pitch"] and check_record(USER, clean) == ""
    new = validate_user_update({"vy": 0.1}, base=base)
    assert check_record(USER, new) == "" and float(new["vx"]) == 0.1 and float(new["pitch"]) == 0.0


def test_record_guard_verdicts_equal_check_record_when_it_skips_repeats():
    """The guard skips the per-field checks for a record whose checked fields are those of the last valid one (the
    ``user`` record re-sent every tick with a new stamp): its verdicts stay those of ``check_record``, and the last
    valid record it falls back to is the newest one accepted."""
    from bruce.shm.schemas import USER, RecordGuard, check_record

    g = RecordGuard(USER)
    seq = []
    for t_ns, mode, vx, pitch in ((1, 1, 0.2, 0.0), (2, 1, 0.2, 0.0), (3, 1, 0.2, np.nan), (4, 1, 0.2, 0.0),
                                  (5, 99, 0.2, 0.0), (6, 1, 0.2, 0.0), (7, 1, 0.25, 0.0), (8, 1, 0.25, 0.0)):
        r = USER.record(t_ns=t_ns, mode=mode, vx=vx)
        r["pitch"] = pitch
        seq.append(r)
    faults = 0
    for r in seq:
        ok = check_record(USER, r) == ""
        got = g.accept(r)
        faults += not ok
        assert (got is r) == ok and g.faults == faults
        assert int(g.last["t_ns"]) == (int(r["t_ns"]) if ok else int(got["t_ns"]))
    assert faults == 2 and int(g.last["t_ns"]) == 8
