"""The run figure (fig. 4.4 style) from a log and a summary, and the slats it draws being the simulated ones."""

from __future__ import annotations

import re

import numpy as np

from bruce.sim.run_plot import plot_run
from bruce.sim.settings import load_sim_settings
from bruce.sim.terrain import slats_of, slats_xml


def _log(n: int = 200) -> dict[str, np.ndarray]:
    t = np.arange(n) * 0.002
    com = np.stack([0.3 * t, 0.02 * np.sin(8 * t), np.full(n, 0.36)], axis=1)
    feet = np.zeros((n, 2, 3))
    feet[:, 0, 1], feet[:, 1, 1] = -0.07, 0.07
    contact = np.ones((n, 2), bool)
    return {"t": t, "com": com, "dcm_est": com + 0.01, "feet": feet, "contact": contact,
            "stance_plan": np.where(t < 0.2, 0, 1), "T_step_plan": np.full(n, 0.24)}


def test_slats_drawn_are_the_simulated_ones():
    p = load_sim_settings().terrain
    boxes = slats_of("slats@3", p)
    xml = slats_xml(dict(p["slats"], seed=3))
    pos = [float(m) for m in re.findall(r'pos="([-0-9.]+) 0 ', xml)]
    assert len(boxes) == len(pos) > 0
    assert np.allclose([x + length / 2 for x, length, _w, _h in boxes], pos, atol=1e-5)
    assert slats_of("flat", p) == []


def test_plot_of_a_pushed_run_on_slats(tmp_path):
    summary = {"scenario": "slats", "terrain": "slats", "fell": False, "t_fell": None, "steps": 2,
               "mean_velocity": [0.3, 0.0, 0.0],
               "pushes": [{"t": 0.1, "force": 12.0, "angle": 90.0, "duration": 0.1}]}
    out = tmp_path / "run.png"
    plot_run(_log(), summary, str(out))
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
