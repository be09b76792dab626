"""The survival map from a results table (rows as run.py writes them; no simulation here)."""

from __future__ import annotations

import pyarrow as pa
import pytest

from bruce.campaign.plot import plot_campaign
from bruce.errors import UserError


def test_survival_map_is_written(tmp_path):
    rows = [{"run": i, "status": "ok" if i != 5 else "failed", "survived": i % 3 != 0 if i != 5 else None,
             "in.push_angle": 36.0 * i, "in.push_force": 15.0, "in.vx": 0.1 * (i % 4),
             "sim.mean_velocity.0": 0.09 * (i % 4) if i != 5 else None,
             "phase.0.fraction": (0.1 * i) % 1.0 if i != 2 else None, "phase.0.stance": i % 2,
             "sim.scenario": "walk"} for i in range(10)]
    out = tmp_path / "map.png"
    plot_campaign(pa.Table.from_pylist(rows), str(out), "t")
    assert out.stat().st_size > 10_000
    with pytest.raises(UserError):
        plot_campaign(pa.table({}), str(tmp_path / "empty.png"))
