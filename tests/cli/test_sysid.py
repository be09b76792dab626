"""`bruce sysid plan|run|fit|apply` end to end on a short plan in MuJoCo (perturbed "true" robot)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bruce.config import load_robot


@pytest.fixture(scope="module")
def workflow(tmp_path_factory):
    from tests.conftest import run_cli

    d = tmp_path_factory.mktemp("sysid")
    plan, rec, fit = d / "plan.toml", d / "rec.npz", d / "fit.json"
    r = run_cli("sysid", "plan", "--out", str(plan), "--iters", "2", "--starts", "1", "--periods", "1",
                "--base-frequency", "0.5", "--json")
    assert r.returncode == 0, r.stderr
    planned = json.loads(r.stdout)
    r = run_cli("sysid", "run", str(plan), "--sim", "--perturb", "seed=2", "--noise", "0.002", "--record",
                str(rec), "--json")
    assert r.returncode == 0, r.stderr
    ran = json.loads(r.stdout)
    r = run_cli("sysid", "fit", str(rec), "--json", "--out", str(fit))
    assert r.returncode == 0, r.stderr
    return d, planned, ran, json.loads(r.stdout)


def test_plan_is_feasible(workflow):
    _, planned, _, _ = workflow
    assert planned["feasibility"]["within_limits"]
    assert np.isfinite(planned["condition_number"]) and planned["condition_number"] > 1


def test_run_records_perturbed_robot(workflow):
    d, _, ran, _ = workflow
    assert ran["perturb_seed"] == 2 and ran["tracking_err_max_rad"] < 0.05
    with np.load(d / "rec.npz") as z:
        assert int(z["perturb_seed"]) == 2
        assert set(np.unique(z["segment"])) == {0, 1, 2}
        assert not np.allclose(z["true_params"], z["nominal_params"])


def test_fit_reduces_heldout_rms_and_is_consistent(workflow):
    _, _, _, rep = workflow
    assert rep["rms_reduction"] >= 5.0
    assert rep["physically_consistent"]
    for b in rep["bodies"]:
        assert b["mass"] > 0 and b["pseudo_inertia_min_eig"] > 0
    assert rep["identifiable_rel_err"] < 0.3 * rep["identifiable_rel_err_nominal"]
    assert "mass_rel_err_max" in rep
    # the hanger load cell makes the total mass identifiable (per-link masses are not: docs/sysid.md)
    assert rep["wrench_rows"] and "body" in [b["body"] for b in rep["bodies"]]
    assert rep["fitted_mass_sum_rel_err"] < 0.005 < rep["fitted_mass_sum_rel_err_nominal"]


def test_apply_writes_next_to_config_never_overwrites(workflow, cli):
    d, _, _, _ = workflow
    out = d / "robot.identified.toml"
    r = cli("sysid", "apply", str(d / "fit.json"), "--out", str(out), "--json")
    assert r.returncode == 0, r.stderr
    ident = load_robot(out)
    fit = json.loads((d / "fit.json").read_text())
    knee = next(b for b in fit["report"]["bodies"] if b["body"] == "knee_r")
    assert ident.links["knee_r"].mass == pytest.approx(knee["mass"], rel=1e-6)
    assert ident.kin == load_robot().kin
    before = out.read_text()
    r = cli("sysid", "apply", str(d / "fit.json"), "--out", str(out))
    assert r.returncode == 2 and "exists" in r.stderr and out.read_text() == before


@pytest.mark.parametrize("args", [("run", "x.toml", "--robot", "--record", "r.npz"),
                                  ("run", "missing.toml", "--sim", "--record", "r.npz"),
                                  ("fit", "missing.npz")])
def test_bad_input_one_line_exit_2(cli, tmp_path, args):
    r = cli("sysid", *args)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1


def test_bad_perturb_spec(cli, workflow):
    d, _, _, _ = workflow
    r = cli("sysid", "run", str(d / "plan.toml"), "--sim", "--perturb", "seed=x", "--record", str(d / "x.npz"))
    assert r.returncode == 2 and "--perturb" in r.stderr
