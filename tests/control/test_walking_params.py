"""config/walking.toml -> WalkingParams: the file is the one source (no code defaults), every key required."""

from __future__ import annotations

import dataclasses

import pytest

from bruce.config import load_toml
from bruce.control.walking_params import WalkingParams, load_walking_params
from bruce.errors import ConfigError


def _write(tmp_path, d: dict) -> str:
    path = tmp_path / "walking.toml"
    path.write_text("".join(f"{k} = {v!r}\n".replace("'", '"') for k, v in d.items()))
    return str(path)


def test_every_field_comes_from_the_file():
    assert all(f.default is dataclasses.MISSING for f in dataclasses.fields(WalkingParams))
    d = load_toml("walking")
    assert set(d) == {f.name for f in dataclasses.fields(WalkingParams)}
    assert dataclasses.asdict(load_walking_params()) == d


def test_a_missing_key_is_one_line(tmp_path):
    d = load_toml("walking")
    d.pop("landing_blank")
    with pytest.raises(ConfigError, match="missing key 'landing_blank'"):
        load_walking_params(_write(tmp_path, d))
