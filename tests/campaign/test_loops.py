"""The loops of independent evaluations take a ``map_fn`` (the CLI passes the Dask engine's): the same answers through
an executor as in the loop's own serial map. Here the executor is a process pool-free stand-in that still pickles
each call (the Dask path itself: tests/campaign/test_engine.py::test_loops_on_the_cluster)."""

from __future__ import annotations

import pickle

import cloudpickle
import numpy as np

from bruce.analysis import biped5 as B


def pickling_map(f, items):
    """``map`` that ships ``f`` and each item through (cloud)pickle as an executor does."""
    g = pickle.loads(cloudpickle.dumps(f))
    return [pickle.loads(cloudpickle.dumps(g(pickle.loads(cloudpickle.dumps(x))))) for x in items]


def test_design_optimizer_through_an_executor_is_at_least_as_good():
    serial = B.optimize("ma", "xy", "2", 1, levels=2, de_maxiter=2, progress=None)
    mapped = B.optimize("ma", "xy", "2", 1, levels=2, de_maxiter=2, progress=None, map_fn=pickling_map)
    assert mapped.stage_best["grid"] == serial.stage_best["grid"]          # the same grid, evaluated elsewhere
    assert mapped.objective >= serial.stage_best["grid"]
    assert set(mapped.stage_best) == {"grid", "de", "multistart"}
    # the reported design scores the reported objective
    cfg = B.load_biped5()
    assert B.grid_objectives(mapped.params, 1, cfg).objective("ma", "xy", "2") == np.float64(mapped.objective)


def test_rom_region_through_an_executor_is_the_same():
    from bruce.control.dcm.params import experiment_table, load_gait
    from bruce.control.rom.experiments import Experiment, force_region

    g = load_gait("rom", None)
    exp = Experiment.from_table(experiment_table("rom", None))
    serial = force_region(g, exp, 2, tol=25.0)
    assert force_region(g, exp, 2, tol=25.0, map_fn=pickling_map) == serial


def test_sysid_excitation_starts_through_an_executor_are_the_same():
    from bruce.config import load_robot
    from bruce.sysid.excitation import optimize_excitation
    from bruce.sysid.settings import load_sysid_settings

    robot = load_robot()
    s = load_sysid_settings().excitation
    a = optimize_excitation(robot, s, seed=1, iterations=1, starts=2)
    b = optimize_excitation(robot, s, seed=1, iterations=1, starts=2, map_fn=pickling_map)
    assert a[1:] == b[1:] and np.array_equal(a[0].a, b[0].a) and np.array_equal(a[0].b, b[0].b)
