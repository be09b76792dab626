"""config/gait.toml sets: one spelling of BRUCE's gaits across the commands."""

from __future__ import annotations

import pytest

from bruce.control.dcm.params import load_gait, load_gait_table, resolve_set, set_name_in
from bruce.errors import ConfigError


def test_a_gait_is_named_as_bruce_sim_names_it_or_by_its_set():
    table = load_gait_table()
    assert set_name_in(table, "walk") == "bruce.walk"
    assert set_name_in(table, "bruce.hop1") == "bruce.hop1"
    assert set_name_in(table, "rom") == "rom"                     # a top-level set keeps its own name
    assert load_gait("walk") == load_gait("bruce.walk")
    assert resolve_set(table, "hop1", 0) == resolve_set(table, "bruce.hop1", 0)
    with pytest.raises(ConfigError, match="gait set 'wlak' not found"):
        load_gait("wlak")
