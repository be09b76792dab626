"""bruce.sim.settings: config/sim.toml as SimSettings, the derived physics substeps, overrides.

(Typed/ranged values and unknown keys of every table are asserted by tests/test_config.py::test_sim_*.)"""

from __future__ import annotations

import numpy as np
import pytest

from bruce.config import config_dir, load_toml
from bruce.errors import ConfigError
from bruce.sim.settings import TERRAIN_KEYS, load_sim_settings


def test_the_file_is_the_one_source():
    s = load_sim_settings()
    d = load_toml("sim")
    assert s.timestep == d["physics"]["timestep"] and s.control_rate_hz == d["physics"]["control_rate_hz"]
    assert s.contact_solref == d["physics"]["contact_solref"]
    assert s.damping_kd == d["driver"]["damping_kd"] and s.seed == d["imu"]["seed"]
    assert isinstance(s.accel_bias, np.ndarray) and s.accel_bias.shape == (3,) and s.accel_bias.dtype == float
    assert set(s.terrain) <= set(TERRAIN_KEYS) and s.terrain == d["terrain"]


def test_substeps_and_control_dt_follow_timestep_and_rate():
    s = load_sim_settings()
    assert s.substeps == round(1.0 / (s.timestep * s.control_rate_hz))
    assert s.control_dt == pytest.approx(1.0 / s.control_rate_hz, rel=1e-12)
    f = load_sim_settings(timestep=0.001, control_rate_hz=250.0)
    assert (f.substeps, f.control_dt) == (4, 0.004)


def test_overrides_replace_single_fields_only():
    base, s = load_sim_settings(), load_sim_settings(damping_kd=2.0, seed=7)
    assert (s.damping_kd, s.seed) == (2.0, 7)
    assert s.timestep == base.timestep and s.command_deadline_s == base.command_deadline_s


@pytest.mark.parametrize("over", [dict(timestep=0.0007), dict(timestep=0.004, control_rate_hz=500.0)])
def test_a_rate_that_is_not_a_whole_number_of_physics_steps_is_a_config_error(over):
    with pytest.raises(ConfigError, match=r"1/\(timestep\*control_rate_hz\) must be a positive integer"):
        load_sim_settings(**over)


def test_a_missing_section_is_one_line(tmp_path):
    text = (config_dir() / "sim.toml").read_text().replace("[driver]", "[driver_x]")
    p = tmp_path / "sim.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        load_sim_settings(str(p))
    assert "\n" not in str(e.value) and "sim.toml" in str(e.value)
