"""bruce.sysid.files: plan/record/fit files and the reviewed robot.toml: round trips, nothing overwritten
silently, one-line UserErrors for a bad file."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bruce.config import config_dir
from bruce.errors import UserError
from bruce.sysid import files as F
from bruce.sysid.excitation import FourierTrajectory
from bruce.sysid.params import BODY_NAMES, N_PARAMS, link_to_params, robot_params

NP = N_PARAMS * len(BODY_NAMES)


def _traj(seed=0, L=3):
    rng = np.random.default_rng(seed)
    return FourierTrajectory(0.2, rng.normal(size=10), rng.normal(size=(10, L)), rng.normal(size=(10, L)))


def _one_line(e):
    assert "\n" not in str(e.value)
    return str(e.value)


def test_plan_round_trips_bit_for_bit_and_is_never_overwritten_silently(tmp_path):
    p = tmp_path / "plan.toml"
    exc, val = _traj(0), _traj(1)
    F.write_plan(p, {"excitation": exc, "validation": val}, {"harmonics": 3, "note": "x"})
    e2, v2, meta = F.read_plan(p)
    for a, b in ((exc, e2), (val, v2)):
        assert a.f0 == b.f0
        np.testing.assert_array_equal(a.offset, b.offset)
        np.testing.assert_array_equal(a.a, b.a)
        np.testing.assert_array_equal(a.b, b.b)
    assert meta == {"harmonics": 3, "note": "x"}
    with pytest.raises(UserError, match="exists; pass --force"):
        F.write_plan(p, {"excitation": exc}, {})
    F.write_plan(p, {"excitation": exc}, {}, force=True)
    assert F.read_plan(p)[1] is None   # no validation table


def test_bad_plans_are_one_line_user_errors(tmp_path):
    assert "plan file not found" in _one_line(pytest.raises(UserError, F.read_plan, tmp_path / "no.toml"))
    bad = tmp_path / "bad.toml"
    bad.write_text("[meta\n")
    assert "cannot parse plan" in _one_line(pytest.raises(UserError, F.read_plan, bad))
    bad.write_text("[meta]\nx = 1\n")
    assert "no [excitation] table" in _one_line(pytest.raises(UserError, F.read_plan, bad))


def test_record_round_trip_and_its_checks(tmp_path):
    rec = {"q": np.ones((5, 10)), "dq": np.zeros((5, 10)), "tau": np.zeros((5, 10)), "segment": np.zeros(5, int),
           "dt_record": np.array(0.002)}
    p = tmp_path / "rec.data"   # any name: np.savez would have appended .npz
    F.save_record(p, rec)
    assert p.exists() and not (tmp_path / "rec.data.npz").exists()
    got = F.load_record(p)
    assert set(got) == set(rec) and np.array_equal(got["q"], rec["q"])
    with pytest.raises(UserError):
        F.save_record(p, rec)
    p2 = tmp_path / "partial.npz"
    F.save_record(p2, {k: v for k, v in rec.items() if k != "tau"})
    assert "not a sysid record (missing 'tau')" in _one_line(pytest.raises(UserError, F.load_record, p2))
    junk = tmp_path / "junk.npz"
    junk.write_text("not a zip")
    assert "cannot read record" in _one_line(pytest.raises(UserError, F.load_record, junk))
    assert "record not found" in _one_line(pytest.raises(UserError, F.load_record, tmp_path / "none.npz"))


def test_fit_round_trip_and_its_checks(tmp_path, robot):
    p = tmp_path / "fit.json"
    params = robot_params(robot)
    F.save_fit(p, params, ["knee_r"], {"rms": np.float64(0.5)})
    got, bodies, report = F.load_fit(p)
    np.testing.assert_array_equal(got, params)
    assert bodies == ["knee_r"] and report == {"rms": 0.5}
    assert json.loads(p.read_text())["format"] == "bruce-sysid-fit-1"
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"params": [0.0] * 3, "bodies": []}))
    assert f"expected {NP} parameters" in _one_line(pytest.raises(UserError, F.load_fit, bad))
    bad.write_text(json.dumps({"params": [0.0] * NP, "bodies": ["tail"]}))
    assert "known body names" in _one_line(pytest.raises(UserError, F.load_fit, bad))
    bad.write_text("{")
    assert "not a sysid fit file" in _one_line(pytest.raises(UserError, F.load_fit, bad))


def test_identified_toml_replaces_only_the_named_links_and_loads(tmp_path, robot):
    nominal = config_dir() / "robot.toml"
    params = robot_params(robot).copy()
    i = BODY_NAMES.index("knee_r") * N_PARAMS
    params[i] *= 1.1                           # 10 % heavier right shank, same COM (first moment scaled too)
    params[i + 1:i + 4] *= 1.1
    out = tmp_path / "robot_identified.toml"
    parsed = F.write_identified(out, robot, nominal, params, ["knee_r"], "identified by test\nline two")
    text = out.read_text()
    assert text.startswith("# identified by test\n# line two\n")
    assert parsed.links["knee_r"].mass == pytest.approx(1.1 * robot.links["knee_r"].mass, rel=1e-8)
    np.testing.assert_allclose(parsed.links["knee_r"].com, robot.links["knee_r"].com, atol=1e-9)
    np.testing.assert_array_equal(link_to_params(parsed.links["knee_l"]), link_to_params(robot.links["knee_l"]))
    assert text.count("# identified (bruce sysid apply)") == 1
    with pytest.raises(UserError, match="refusing to overwrite the nominal robot.toml"):
        F.write_identified(nominal, robot, nominal, params, ["knee_r"], "x", force=True)
    without = nominal.read_text().replace("[links.knee_l]", "[links_old.knee_l]")
    with pytest.raises(UserError, match=r"robot.toml has no \[links.knee_l\] section"):
        F.identified_toml(without, params, ["knee_l"], "")
