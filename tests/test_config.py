"""Config files are typed and range-checked, the key named in one line; unknown keys are errors (#19).

Each case edits one line of a copy of the real file (the attack the issue lists) and loads it with the real loader.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import subprocess
import sys

import pytest

from bruce.config import config_dir, load_toml, parse_robot
from bruce.errors import ConfigError
from bruce.hw import settings as S
from bruce.hw.settings import load_hardware
from bruce.sim.settings import load_sim_settings


def edited(tmp_path, name: str, section: str, key: str, value: str | None, add: str | None = None):
    """A copy of config/<name>.toml with ``key`` of ``[section]`` set to ``value`` (or the line ``add`` appended
    to the section)."""
    text = (config_dir() / f"{name}.toml").read_text()
    head = re.search(rf"(?m)^\[{re.escape(section)}\]\s*(#.*)?$", text)
    assert head, section
    start = head.end()
    nxt = re.search(r"(?m)^\[", text[start:])
    end = start + nxt.start() if nxt else len(text)
    body = text[start:end]
    if add is not None:
        body = body.rstrip("\n") + "\n" + add + "\n\n"
    else:
        body, n = re.subn(rf"(?m)^{re.escape(key)}\s*=.*$", f"{key} = {value}", body, count=1)
        assert n == 1, (section, key)
    p = tmp_path / f"{name}.toml"
    p.write_text(text[:start] + body + text[end:])
    return p


def one_line(e: pytest.ExceptionInfo, *words: str) -> None:
    msg = str(e.value)
    assert "\n" not in msg and all(w in msg for w in words), msg


@pytest.mark.parametrize("section,key,value,words", [
    ("links.body", "mass", '"heavy"', ("links.body.mass", "number")),
    ("links.body", "mass", "1e300", ("links.body.mass", "out of range")),
    ("links.knee_r", "mass", "-1.0", ("links.knee_r.mass", "out of range")),
    ("links.body", "com", "[0.0, nan, 0.0]", ("links.body.com",)),
    ("kinematics", "hx", '"far"', ("kinematics.hx",)),
    ("imu", "position", "[0.0, 0.0]", ("imu.position",)),
])
def test_robot_values_are_typed_and_ranged(tmp_path, section, key, value, words):
    p = edited(tmp_path, "robot", section, key, value)
    with pytest.raises(ConfigError) as e:
        parse_robot(load_toml(p), source=str(p))
    one_line(e, *words)


@pytest.mark.parametrize("section,line,words", [
    ("imu", "positon = [0.01, 0.0, 0.05]", ("imu", "positon")),     # the typo that put the IMU at the origin
    ("links.body", "masss = 2.0", ("links.body", "masss")),
    ("kinematics", "hxx = 0.1", ("kinematics", "hxx")),
])
def test_robot_unknown_keys_are_errors(tmp_path, section, line, words):
    p = edited(tmp_path, "robot", section, "", None, add=line)
    with pytest.raises(ConfigError) as e:
        parse_robot(load_toml(p), source=str(p))
    one_line(e, "unknown key", *words)


@pytest.mark.parametrize("section,key,value,words", [
    ("physics", "timestep", "nan", ("timestep", "finite")),
    ("physics", "timestep", '"fast"', ("timestep", "number")),
    ("physics", "control_rate_hz", "0", ("control_rate_hz", "out of range")),
    ("driver", "command_deadline_s", "1e9", ("command_deadline_s", "out of range")),   # would never damp
    ("driver", "command_deadline_s", "-1", ("command_deadline_s", "out of range")),
    ("driver", "damping_kd", "-0.5", ("damping_kd", "out of range")),
    ("imu", "seed", "1.5", ("seed", "integer")),
])
def test_sim_values_are_typed_and_ranged(tmp_path, section, key, value, words):
    p = edited(tmp_path, "sim", section, key, value)
    with pytest.raises(ConfigError) as e:
        load_sim_settings(str(p))
    one_line(e, *words)


def test_sim_unknown_key_is_an_error(tmp_path):
    p = edited(tmp_path, "sim", "driver", "", None, add="comand_deadline_s = 0.01")
    with pytest.raises(ConfigError) as e:
        load_sim_settings(str(p))
    one_line(e, "unknown key", "comand_deadline_s")


@pytest.mark.parametrize("section,key,value,words", [
    ("driver", "stale_latch_s", "inf", ("stale_latch_s", "finite")),
    ("driver", "command_deadline_s", "1e9", ("command_deadline_s", "out of range")),
    ("driver", "command_deadline_s", "-1", ("command_deadline_s", "out of range")),
    ("driver", "damping_kd", "-0.5", ("damping_kd", "out of range")),
    ("bear", "watchdog_us", "0", ("watchdog_us", "out of range")),           # 0 switches the watchdog off
    ("bear", "watchdog_us", "2e4", ("watchdog_us", "integer")),
    ("bear", "port", "5", ("port", "string")),
    ("can", "p_max", "-12.5", ("p_max", "> 0")),
    ("bear", "gains_iq", '["a", 0.0, 0.0]', ("gains_iq", "list of finite numbers")),
])
def test_hardware_values_are_typed_and_ranged(tmp_path, section, key, value, words):
    p = edited(tmp_path, "hardware", section, key, value)
    with pytest.raises(ConfigError) as e:
        load_hardware(str(p))
    one_line(e, *words)


def test_hardware_unknown_key_is_an_error(tmp_path):
    p = edited(tmp_path, "hardware", "driver", "", None, add="stale_lacth_s = 0.5")
    with pytest.raises(ConfigError) as e:
        load_hardware(str(p))
    one_line(e, "unknown key", "stale_lacth_s")


def test_the_shipped_files_pass():
    parse_robot(load_toml(config_dir() / "robot.toml"))
    load_sim_settings()
    load_hardware()


def test_a_bad_config_is_one_line_exit_2_on_the_command_line(tmp_path):
    d = tmp_path / "config"
    shutil.copytree(config_dir(), d)
    p = edited(tmp_path, "robot", "links.body", "mass", '"heavy"')
    shutil.copy(p, d / "robot.toml")
    r = subprocess.run([sys.executable, "-m", "bruce.cli.main", "shm", "ls"], capture_output=True, text=True,
                       env={**os.environ, "BRUCE_CONFIG_DIR": str(d)}, timeout=120)
    assert r.returncode == 2 and "links.body.mass" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


# ---------------------------------------------------------------- the controllers' files (gait, wbc, estimator, walking)
def _with_line(tmp_path, name: str, section: str | None, line: str):
    """A copy of config/<name>.toml with ``line`` added at the top level (``section`` None) or at the end of
    ``[section]``."""
    if section is not None:
        return edited(tmp_path, name, section, "", None, add=line)
    text = (config_dir() / f"{name}.toml").read_text()
    head = re.search(r"(?m)^\[", text)
    cut = head.start() if head else len(text)
    p = tmp_path / f"{name}.toml"
    p.write_text(text[:cut].rstrip("\n") + "\n" + line + "\n\n" + text[cut:])
    return p


def _load(name: str, path) -> None:
    from bruce.control.dcm.params import load_gait
    from bruce.control.estimator import load_estimator_params
    from bruce.control.wbc.params import load_wbc_params
    from bruce.control.walking_params import load_walking_params

    {"gait": lambda p: load_gait("bruce.walk", p), "wbc": load_wbc_params, "estimator": load_estimator_params,
     "walking": load_walking_params}[name](str(path))


@pytest.mark.parametrize("name,section,line,words", [
    ("walking", None, "vx_mxa = 0.3", ("walking.toml", "unknown key", "vx_mxa")),
    ("gait", "bruce.walk", "T_ss = 0.3", ("gait.toml", "bruce.walk", "T_ss")),
    ("gait", "bruce.walk", "stlye = { kind = \"walk\" }", ("gait.toml", "stlye")),
    ("wbc", None, "gian = 1", ("wbc.toml", "unknown key", "gian")),
    ("wbc", "qp", "eps_abss = 1e-3", ("wbc.toml [qp]", "unknown key", "eps_abss")),
    ("wbc", "phase.double", "torso_x = { w = [1.0, 1.0, 1.0] }", ("wbc.toml [phase.double]", "torso_x")),
    ("estimator", "imu", "gyro_bais = [0.0, 0.0, 0.0]", ("estimator.toml [imu]", "unknown key", "gyro_bais")),
    ("estimator", "kalman", "foot_slipp = 0.01", ("estimator.toml [kalman]", "unknown key", "foot_slipp")),
    ("estimator", None, "[imus]", ("estimator.toml", "unknown key", "imus")),
])
def test_controller_files_unknown_keys_are_errors(tmp_path, name, section, line, words):
    """Attack: a typo in a controller's file (the IMU-at-the-origin kind of mistake) left a parameter at its
    default silently; now it is one line naming the file and the key."""
    p = _with_line(tmp_path, name, section, line)
    with pytest.raises(ConfigError) as e:
        _load(name, p)
    one_line(e, *words)


@pytest.mark.parametrize("name,section,key,value,words", [
    ("walking", None, "vx_max", "1e9", ("walking.toml.vx_max", "out of range")),
    ("walking", None, "shift_time", '"slow"', ("walking.toml.shift_time", "number")),
    ("walking", None, "first_stance", '"x"', ("walking.toml.first_stance", "'x'")),
    ("wbc", "qp", "fz_max", "nan", ("wbc.toml [qp].fz_max", "finite")),
    ("wbc", "qp", "max_iter", "0", ("wbc.toml [qp].max_iter", "out of range")),
    ("wbc", "safety", "tilt_time_s", "-1.0", ("wbc.toml [safety].tilt_time_s", "out of range")),
    ("estimator", "limits", "dt_max", "inf", ("estimator.toml [limits].dt_max", "finite")),
    ("estimator", "kalman", "foot_slip", "0.0", ("estimator.toml [kalman].foot_slip", "out of range")),
    ("estimator", "imu", "alpha_gyro", "2.0", ("estimator.toml [imu].alpha_gyro", "out of range")),
])
def test_controller_files_values_are_typed_and_ranged(tmp_path, name, section, key, value, words):
    text = (config_dir() / f"{name}.toml").read_text()
    if section is None:
        new, n = re.subn(rf"(?m)^{re.escape(key)}\s*=.*$", f"{key} = {value}", text, count=1)
        assert n == 1
        p = tmp_path / f"{name}.toml"
        p.write_text(new)
    else:
        p = edited(tmp_path, name, section, key, value)
    with pytest.raises(ConfigError) as e:
        _load(name, p)
    one_line(e, *words)


def test_the_shipped_controller_files_pass():
    for name in ("gait", "wbc", "estimator", "walking"):
        _load(name, config_dir() / f"{name}.toml")


@pytest.mark.parametrize("name,section,line,key", [
    ("walking", None, "vx_mxa = 0.3", "vx_mxa"),
    ("wbc", "qp", "eps_abss = 1e-3", "eps_abss"),
    ("estimator", "imu", "gyro_bais = [0.0, 0.0, 0.0]", "gyro_bais"),
    ("gait", "bruce.walk", "T_ss = 0.3", "T_ss"),
])
def test_a_typo_in_a_controller_file_is_one_line_exit_2_on_the_command_line(tmp_path, name, section, line, key):
    d = tmp_path / "config"
    shutil.copytree(config_dir(), d)
    shutil.copy(_with_line(tmp_path, name, section, line), d / f"{name}.toml")
    r = subprocess.run([sys.executable, "-m", "bruce.cli.main", "sim", "--runner", "inline", "--scenario", "stand",
                        "--duration", "0.01", "--json"], capture_output=True, text=True,
                       env={**os.environ, "BRUCE_CONFIG_DIR": str(d)}, timeout=300)
    errors = [ln for ln in r.stderr.splitlines() if "error" in ln]   # bruce sim says first what it runs
    assert r.returncode == 2 and "Traceback" not in r.stderr and len(errors) == 1, r.stderr[-2000:]
    assert f"{name}.toml" in errors[0] and key in errors[0], errors


@pytest.mark.parametrize("section,line,words", [
    ("terrain.slats", "heigth = 0.01", ("sim.toml [terrain.slats]", "unknown key", "heigth")),
    (None, "[terrain.slat]\nheight = 0.01", ("sim.toml [terrain]", "unknown key", "slat")),
    ("pushes", "force_mx = 100.0", ("sim.toml [pushes]", "unknown key", "force_mx")),
    ("run", "duration = 10.0", ("sim.toml [run]", "unknown key", "duration")),
])
def test_sim_terrain_pushes_run_unknown_keys_are_errors(tmp_path, section, line, words):
    p = _with_line(tmp_path, "sim", section, line)
    with pytest.raises(ConfigError) as e:
        load_sim_settings(str(p))
    one_line(e, *words)


@pytest.mark.parametrize("section,key,value,words", [
    ("pushes", "force_max", "-1.0", ("sim.toml [pushes].force_max", "out of range")),
    ("pushes", "duration_max", "nan", ("sim.toml [pushes].duration_max", "finite")),
    ("run", "duration_max", "0.0", ("sim.toml [run].duration_max", "out of range")),
])
def test_sim_pushes_run_values_are_ranged(tmp_path, section, key, value, words):
    p = edited(tmp_path, "sim", section, key, value)
    with pytest.raises(ConfigError) as e:
        load_sim_settings(str(p))
    one_line(e, *words)


def test_hardware_settings_need_every_key(tmp_path):
    """hardware.toml is the one source of the hardware settings: the classes have no code defaults, and a key left
    out of the file is one line naming it (it used to fall back to a code default silently; one of them, the CAN
    v_max, disagreed with the file)."""
    for cls in (S.BearSettings, S.ImuSettings, S.DriverSettings, S.CanSettings, S.CalibrationSettings,
                S.HealthSettings, S.HardwareSettings):
        assert all(f.default is dataclasses.MISSING for f in dataclasses.fields(cls)), cls
    text = open(os.path.join(config_dir(), "hardware.toml")).read()
    path = tmp_path / "hardware.toml"
    path.write_text(re.sub(r"(?m)^ramp_kd *=.*$", "", text))
    with pytest.raises(ConfigError, match=r"\[driver\]: missing key 'ramp_kd'"):
        S.load_hardware(str(path))


def test_sensor_health_numbers_come_from_estimator_toml(tmp_path):
    """The stale-IMU and stuck-switch rules have their numbers in estimator.toml [sensor_health] (they were code
    defaults): loaded, range-checked with the file, a missing key is one line."""
    from bruce.control.sensor_health import SensorHealthParams, load_sensor_health_params

    assert all(f.default is dataclasses.MISSING for f in dataclasses.fields(SensorHealthParams))
    assert load_sensor_health_params().imu_timeout_s == load_toml("estimator")["sensor_health"]["imu_timeout_s"]
    text = open(os.path.join(config_dir(), "estimator.toml")).read()
    path = tmp_path / "estimator.toml"
    path.write_text(re.sub(r"(?m)^stuck_time_s *=.*$", "", text))
    with pytest.raises(ConfigError, match="missing key 'stuck_time_s'"):
        load_sensor_health_params(str(path))
    path.write_text(re.sub(r"(?m)^imu_timeout_s *=.*$", "imu_timeout_s = -1.0", text))
    with pytest.raises(ConfigError, match="imu_timeout_s"):
        load_sensor_health_params(str(path))


def test_the_demos_parameters_come_from_demos_toml(tmp_path):
    """The chapter 2 demos' numbers (open-loop walking, the seesaw balancer) live in config/demos.toml: no code
    defaults, a typo or a missing key is one line (bruce.config.dataclass_from_table)."""
    from bruce.control.openloop import OpenLoopParams, load_openloop_params
    from bruce.control.seesaw import SeesawGains, load_seesaw_gains

    for cls in (OpenLoopParams, SeesawGains):
        assert sum(f.default is dataclasses.MISSING for f in dataclasses.fields(cls)) >= len(dataclasses.fields(cls)) - 1
    assert load_openloop_params().com_height is None and load_seesaw_gains().gravity_ff is True
    text = open(os.path.join(config_dir(), "demos.toml")).read()
    path = tmp_path / "demos.toml"
    path.write_text(text.replace("swing_height =", "swing_hieght ="))
    with pytest.raises(ConfigError, match="unknown key 'swing_hieght'"):
        load_openloop_params(str(path))
    path.write_text(re.sub(r"(?m)^ki = .*$", "", text))
    with pytest.raises(ConfigError, match=r"\[seesaw\]: missing key 'ki'"):
        load_seesaw_gains(str(path))
    path.write_text(text.replace("gravity_ff = true", "gravity_ff = 1"))
    with pytest.raises(ConfigError, match="gravity_ff: must be true or false"):
        load_seesaw_gains(str(path))
