"""Warm-up of a controller process before the real-time clock starts.

The first tick of a fresh process is slow: numba kernels are compiled or loaded from their cache, pinocchio and OSQP
initialise, the footstep QP and the swing IK run for the first time when the first step starts. In lockstep that
only delays the clock; in real time the simulator (or the robot) does not wait: measured before this module, the low
level's first command came 0.3 s after the clock started and BRUCE fell while standing.

:func:`warm_up_controllers` runs THROWAWAY copies of the controller components against a throwaway MuJoCo simulation
(inline runner, the gait stepping in place), so every code path of the gait has run once in this process. The real
components are not touched: their state is as fresh as if nothing had run.
"""

from __future__ import annotations

import time

from bruce.config import RobotConfig
from bruce.sim.scenario import scenario, with_overrides
from bruce.sim.settings import load_sim_settings
from bruce.threads.stack import PIPELINE, make_component


def warm_up_controllers(robot: RobotConfig, gait: str = "walk", duration_s: float = 1.4) -> float:
    """Run the estimation, high-level and low-level components on ``duration_s`` simulated seconds of ``gait`` in
    place (long enough for the first lift-offs of every gait: the hop1 shift takes 0.8 s). Returns the wall time
    [s] it took."""
    from bruce.threads.inline import run_inline
    from bruce.threads.sim_driver import SimDriverComponent

    t0 = time.perf_counter()
    settings = load_sim_settings()
    sc = with_overrides(scenario("march"), duration=duration_s, gait=gait)
    drv = SimDriverComponent(robot, settings, sc)
    comps = [make_component(n, robot, gait) for n in PIPELINE]
    run_inline(drv, comps, int(round(duration_s / settings.control_dt)))
    return time.perf_counter() - t0
