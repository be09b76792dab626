"""Fig. 4.5's numbers and figure from trajectory logs (synthetic logs here: the simulations are ``bruce rom fig45``)."""

from __future__ import annotations

import numpy as np
import pytest

from bruce.analysis.fig45_plot import plot_fig45, push_deviation
from bruce.cli.main import main


def _log(shift: float, t_push: float = 1.0, n: int = 401, T: float = 4.0) -> dict[str, np.ndarray]:
    """Walking along +x at 0.3 m/s; from the push on the CoM moves ``shift`` [m] to the left over 0.5 s and stays."""
    t = np.linspace(0.0, T, n)
    y = shift * np.clip((t - t_push) / 0.5, 0.0, 1.0)
    com = np.stack([0.3 * t, y, np.full(n, 0.33)], axis=1)
    st = ((t // 0.24) % 2).astype(int)
    feet = np.stack([com + [0, -0.065, -0.33], com + [0, 0.065, -0.33]], axis=1)
    return {"t": t, "com": com, "dcm_est": com.copy(), "feet": feet,
            "contact": np.stack([st == 0, st == 1], axis=1), "stance_plan": st, "T_step_plan": np.full(n, 0.24)}


def test_push_deviation_is_the_distance_from_the_walked_path():
    d = push_deviation(_log(0.05), 1.0, 0.1)
    assert d["max"] == pytest.approx(0.05, abs=1e-6) and d["end"] == pytest.approx(0.05, abs=1e-6)
    assert push_deviation(_log(0.0), 1.0, 0.1)["max"] == pytest.approx(0.0, abs=1e-9)
    assert push_deviation(_log(0.05, T=2.0), 1.0, 0.1) == {"max": None, "end": None}   # ended too early


def test_plot_writes_one_row_per_preview(tmp_path):
    summ = {"fell": False, "t_fell": None, "pushes": [{"t": 1.0, "duration": 0.1, "angle": 90.0}]}
    out = tmp_path / "f45.png"
    plot_fig45({n: (_log(0.02 * n, n=81), summ) for n in (1, 2)}, str(out), "test")
    assert out.stat().st_size > 10_000


@pytest.mark.parametrize("previews", ["0", "1,x", "11"])
def test_fig45_bad_previews_one_line_exit_2(previews, tmp_path, capsys):
    rc = main(["rom", "fig45", "--previews", previews, "--out", str(tmp_path / "a.png")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "--previews" in err, err
