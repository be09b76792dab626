"""Terrains of dissertation section 4.5.2 (bruce.sim.terrain): generated as specified, in the MuJoCo model."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from bruce.errors import UserError
from bruce.model.structure import CONTACT_POINTS
from bruce.sim.driver import MujocoDriver
from bruce.sim.scenario import scenario, with_overrides
from bruce.sim.settings import load_sim_settings
from bruce.sim.terrain import TERRAINS, parse_spec, rough_heights, terrain_model, terrain_xml, with_seed
from bruce.threads.simrun import run_inline_scenario


@pytest.fixture(scope="module")
def settings():
    return load_sim_settings()


def _ray_z(m, d, x, y) -> float:
    """Height of the first static surface under (x, y) [m] (world)."""
    gid = np.array([-1], np.int32)
    dist = mujoco.mj_ray(m, d, np.array([x, y, 1.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1, gid)
    return 1.0 - dist


def test_specs_and_seeds():
    assert parse_spec("rough") == ("rough", None) and parse_spec("rough@7") == ("rough", 7)
    assert with_seed("rough", 3) == "rough@3" and with_seed("rough@3", None) == "rough"
    for bad in ("lava", "rough@x"):
        with pytest.raises(UserError):
            parse_spec(bad)
    assert {"rough", "soft", "sliding"} <= set(TERRAINS)
    s = with_overrides(scenario("walk"), terrain="rough", terrain_seed=5)
    assert s.terrain == "rough@5"
    with pytest.raises(UserError):
        terrain_xml("rough", load_sim_settings().terrain)        # needs its asset: terrain_model


def test_rough_heights_within_bounds_flat_start_and_seeded(robot, settings):
    p = settings.terrain["rough"]
    amp, level = p["amplitude"], p["level"]
    x, y, h = rough_heights(p, 1)
    assert np.abs(h).max() == pytest.approx(amp)                 # variations up to +-1.5 cm, reached
    X, Y = np.meshgrid(x, y)
    assert np.all(h[np.hypot(X, Y) <= p["flat_radius"]] == 0.0)
    assert not np.allclose(h, rough_heights(p, 2)[2]) and np.array_equal(h, rough_heights(p, 1)[2])
    drv = MujocoDriver(robot, settings, terrain="rough@1")
    m, d = drv.model, drv.data
    assert drv.ground_height == pytest.approx(level)
    rng = np.random.default_rng(0)
    z = []
    for _ in range(300):                                          # ahead of the robot, on grid nodes
        i, j = rng.integers(5, len(y) - 5), rng.integers(np.searchsorted(x, 0.3), len(x) - 5)
        zi = _ray_z(m, d, x[j], y[i])
        assert zi == pytest.approx(level + h[i, j], abs=2e-4)     # the model's surface is the generated one
        z.append(zi)
    assert level - amp - 1e-4 <= min(z) and max(z) <= level + amp + 1e-4 and np.std(z) > 0.002
    feet = [d.site(f"{pt}_{leg}").xpos for pt, leg in CONTACT_POINTS]
    assert all(f[2] == pytest.approx(level + settings.start_height_margin, abs=1e-6) for f in feet)


def test_sliding_board_moves_when_pushed_and_rests_otherwise(robot, settings):
    drv = MujocoDriver(robot, settings, terrain="sliding")
    m, d = drv.model, drv.data
    assert m.jnt_qposadr[0] == 0 and m.joint(0).name == "root"    # the robot's free joint stays first
    b0, b1 = (mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, f"board{i}") for i in (0, 1))
    x0, x1 = d.xpos[b0].copy(), d.xpos[b1].copy()
    for k in range(600):                                          # 0.3 s: board0 pushed with 2 N along +x
        d.xfrc_applied[b0, :3] = (2.0, 0.0, 0.0)
        mujoco.mj_step(m, d)
    assert d.xpos[b0, 0] - x0[0] > 0.01                          # 2 N > 0.15 * 0.15 kg * g: it slides
    assert np.allclose(d.xpos[b1], x1, atol=1e-4)                 # the other one lies still
    assert abs(d.xpos[b0, 2] - x0[2]) < 1e-3                      # on the floor, not through it


def test_soft_mat_sinks_a_few_mm_under_standing_bruce(robot, settings):
    s = with_overrides(scenario("stand"), duration=1.5, terrain="soft")
    comp, summary = run_inline_scenario(robot, s, settings=settings)
    drv = comp.drv
    z = np.array([drv.data.site(f"{p}_{leg}").xpos[2] for p, leg in CONTACT_POINTS])
    sink = drv.ground_height - z
    assert not summary["fell"]
    # a 6 mm yoga mat sinking 3.7-4.7 mm (issue 23: 1-2 cm was a thick foam pad, BRUCE fell on it; see
    # config/sim.toml [terrain.soft]); never through the mat
    assert 0.002 <= sink.min() and sink.max() < settings.terrain["soft"]["thickness"], sink
    assert terrain_model("soft", settings.terrain).ground_height == settings.terrain["soft"]["thickness"]
