"""config/sysid.toml, loaded once and checked table by table: the file is the one source of the procedure's numbers."""

from __future__ import annotations

import dataclasses
import os
import re

import pytest

from bruce.config import config_dir
from bruce.errors import ConfigError
from bruce.sysid.settings import SysidSettings, load_sysid_settings


def _variant(tmp_path, text: str) -> str:
    path = tmp_path / "sysid.toml"
    path.write_text(text)
    return str(path)


def test_every_table_loads_without_code_defaults():
    s = load_sysid_settings()
    for part in dataclasses.fields(SysidSettings):
        cls = type(getattr(s, part.name))
        assert all(f.default is dataclasses.MISSING for f in dataclasses.fields(cls)), cls
    assert s.fit.accel == "diff" and s.excitation.harmonics == 4


def test_a_typo_or_a_missing_key_is_one_line(tmp_path):
    text = open(os.path.join(config_dir(), "sysid.toml")).read()
    with pytest.raises(ConfigError, match=r"\[excitation\]: unknown key 'harmonic'"):
        load_sysid_settings(_variant(tmp_path, text.replace("harmonics =", "harmonic =")))
    with pytest.raises(ConfigError, match=r"\[standing\]: missing key 'settle_s'"):
        load_sysid_settings(_variant(tmp_path, re.sub(r"(?m)^settle_s *=.*$", "", text)))
    with pytest.raises(ConfigError, match="accel"):
        load_sysid_settings(_variant(tmp_path, text.replace('accel = "diff"', 'accel = "fd"')))
