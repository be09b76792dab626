"""bruce.control.wbc.params: config/wbc.toml parsed and checked; bad values are one-line ConfigErrors naming the key.

(Table 4.1's numbers, the torque limit and the per-gait overrides are asserted by
tests/control/wbc/test_controller.py::test_config_table_4_1 and ::test_per_gait_tables_override_only_their_tasks.)"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from bruce.config import load_toml
from bruce.control.wbc.params import N_ROWS, PHASE_KEYS, ROWS, parse_wbc_params
from bruce.enums import Phase
from bruce.errors import ConfigError


@pytest.fixture(scope="module")
def table():
    return load_toml("wbc")


def _bad(table, edit):
    d = copy.deepcopy(table)
    edit(d)
    with pytest.raises(ConfigError) as e:
        parse_wbc_params(d)
    msg = str(e.value)
    assert "\n" not in msg
    return msg


def test_rows_tile_the_33_task_rows():
    covered = np.zeros(N_ROWS, int)
    for s in ROWS.values():
        covered[s] += 1
    assert np.all(covered == 1)
    assert set(PHASE_KEYS) == set(Phase)


def test_stance_legs_set_the_normal_force_bounds_and_mu_per_phase(table):
    p = parse_wbc_params(copy.deepcopy(table))
    for ph, active in ((Phase.DOUBLE, [1, 1, 1, 1]), (Phase.RIGHT_STANCE, [1, 1, 0, 0]),
                       (Phase.LEFT_STANCE, [0, 0, 1, 1]), (Phase.FLIGHT, [0, 0, 0, 0])):
        t = p.phases[int(ph)]
        np.testing.assert_array_equal(t.fz_min, np.array(active) * p.fz_min)
        np.testing.assert_array_equal(t.fz_max, np.array(active) * p.fz_max)
        single = ph in (Phase.RIGHT_STANCE, Phase.LEFT_STANCE)
        assert t.mu == (p.mu_single if single else p.mu)
    # the two contact rows of a leg share the config's one 3-vector (toe and heel)
    d = p.phases[int(Phase.DOUBLE)]
    w = d.w[ROWS["contact_r"]]
    np.testing.assert_array_equal(w[:3], w[3:])


def test_friction_mu_single_defaults_to_friction_mu(table):
    d = copy.deepcopy(table)
    del d["qp"]["friction_mu_single"]
    p = parse_wbc_params(d)
    assert p.mu_single == p.mu == table["qp"]["friction_mu"]


def test_angular_momentum_kp_may_be_left_out_but_not_its_kd(table):
    def drop(key):
        def edit(d):
            for ph in d["phase"].values():
                ph["angular_momentum"].pop(key, None)
        return edit
    d = copy.deepcopy(table)
    drop("kp")(d)
    p = parse_wbc_params(d)
    assert np.all(p.phases[int(Phase.DOUBLE)].kp[ROWS["angular_momentum"]] == 0.0)
    assert "missing 'kd'" in _bad(table, drop("kd"))


def test_one_line_errors_name_the_file_and_the_key(table):
    assert "wbc.toml [qp].eps_abs" in _bad(table, lambda d: d["qp"].__setitem__("eps_abs", 2.0))
    assert "max_iter" in _bad(table, lambda d: d["qp"].__setitem__("max_iter", 1.5))       # an integer
    assert "unknown key 'frictoin_mu'" in _bad(table, lambda d: d["qp"].__setitem__("frictoin_mu", 0.5))
    assert "gate_contacts: must be true or false" in _bad(table, lambda d: d["qp"].__setitem__("gate_contacts", 1))
    assert "pd.stance_kp" in _bad(table, lambda d: d["pd"].__setitem__("stance_kp", [1.0, 2.0]))
    assert "missing task 'torso'" in _bad(table, lambda d: d["phase"]["double"].pop("torso"))
    assert "expected 3 finite numbers >= 0" in _bad(
        table, lambda d: d["phase"]["double"]["torso"].__setitem__("w", [1.0, -1.0, 1.0]))
    assert "missing section or key" in _bad(table, lambda d: d.pop("safety"))
