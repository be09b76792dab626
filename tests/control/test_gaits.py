"""bruce.control.gaits: a gait set's style from config/gait.toml, inherited key by key from its base set.

(The gait ids, the per-gait kinds and the bad-kind/hop_leg/unknown/missing-key errors are asserted by
tests/scenarios/test_gaits.py::test_gait_sets_load_and_ids_round_trip.)"""

from __future__ import annotations

import dataclasses

import pytest

from bruce.control.dcm.params import load_gait_table
from bruce.control.gaits import KINDS, OPTIONAL_STYLE_KEYS, GaitStyle, load_style, parse_style, style_table
from bruce.errors import ConfigError


@pytest.fixture(scope="module")
def table():
    return load_gait_table()


def test_the_walk_style_lists_every_required_key(table):
    walk = table["bruce"]["walk"]["style"]
    required = {f.name for f in dataclasses.fields(GaitStyle)} - set(OPTIONAL_STYLE_KEYS)
    assert required <= set(walk)
    s = load_style("bruce.walk")
    assert s.kind == "biped" and s.kind in KINDS
    assert s.shift_fraction is None and s.shift_time is None  # optional: config/walking.toml's shift applies


def test_style_inherits_key_by_key_through_the_base_chain(table):
    hop1, hop2 = load_style("bruce.hop1"), load_style("bruce.hop2")
    own2 = table["bruce"]["hop2"]["style"]
    assert table["bruce"]["hop2"]["base"] == "bruce.hop1"
    # a key hop2 does not set comes from hop1 (which set it over walk's)...
    assert "hold_height" not in own2
    assert hop2.hold_height == hop1.hold_height
    assert "hop_leg" not in own2 and hop2.hop_leg == hop1.hop_leg
    # ...a key it sets is its own
    assert hop2.kind == "hop2" and hop2.hold_time == own2["hold_time"]
    # walk's keys reach hop2 through hop1 when neither changes them
    walk = load_style("bruce.walk")
    untouched = [k for k in table["bruce"]["walk"]["style"]
                 if k not in table["bruce"]["hop1"]["style"] and k not in own2]
    for k in untouched:
        assert getattr(hop2, k) == getattr(walk, k), k
    # style_table is the merged dict load_style parses
    assert parse_style(style_table(table, "bruce.hop2"), "bruce.hop2") == hop2


@pytest.mark.parametrize("key,value", [("feet_width", 0.0), ("hold_time", -0.1), ("push_time", 0.0),
                                       ("liftoff_speed", -0.5)])
def test_bad_values_are_one_line_config_errors(table, key, value):
    walk = style_table(table, "bruce.walk")
    with pytest.raises(ConfigError) as e:
        parse_style({**walk, key: value}, "bruce.x")
    assert str(e.value).startswith("bruce.x.style") and "\n" not in str(e.value)


def test_base_chain_too_deep_and_unknown_set_are_config_errors():
    loop = {"a": {"base": "b", "T_s": 0.2}, "b": {"base": "a", "T_s": 0.2}}
    with pytest.raises(ConfigError, match="too deep"):
        style_table(loop, "a")
    with pytest.raises(ConfigError):
        load_style("bruce.moonwalk")
