"""Which components make up the stack, in pipeline order (shared by every runner)."""

from __future__ import annotations

from dataclasses import dataclass, replace

from bruce.config import RobotConfig, load_runtime
from bruce.errors import UserError
from bruce.sim.settings import SimSettings, load_sim_settings
from bruce.threads.component import Component

PIPELINE = ("estimation", "high_level", "low_level")
"""Control components after the driver, in the order a tick flows through them."""


@dataclass(frozen=True)
class Rates:
    """The loop rates of one stack (``config/runtime.toml`` ``[rates]``, issue 22): estimation and the high level
    at ``state_hz``, the low level at ``wbc_hz`` [Hz]. ``wbc_hz`` None: the stack as it always ran (every loop at the
    driver's rate, sim.toml ``control_rate_hz``; nothing is overridden)."""

    state_hz: int
    wbc_hz: int | None = None

    @property
    def every(self) -> int:
        """Driver ticks per state tick: estimation and the high level step at ticks ``k % every == 0``."""
        return 1 if self.wbc_hz is None else self.wbc_hz // self.state_hz

    def argv(self) -> list[str]:
        """The child process's option (none for the default stack)."""
        return [] if self.wbc_hz is None else ["--wbc-rate", str(self.wbc_hz)]


def stack_rates(wbc_rate: int | None) -> Rates:
    """``--wbc-rate``: checked against ``config/runtime.toml`` ``[rates] wbc_hz`` (UserError: one line, exit 2)."""
    cfg = load_runtime()
    if wbc_rate is None:
        return Rates(cfg.state_rate_hz)
    if wbc_rate not in cfg.wbc_rates_hz:
        raise UserError(f"--wbc-rate {wbc_rate}: the stack supports {', '.join(map(str, cfg.wbc_rates_hz))} Hz "
                        "(config/runtime.toml [rates] wbc_hz)")
    return Rates(cfg.state_rate_hz, int(wbc_rate))


def driver_settings(rates: Rates, settings: SimSettings | None = None) -> SimSettings:
    """The simulated driver's settings (``settings``, None: ``config/sim.toml``): above the state rate it ticks at
    the WBC rate, the physics timestep unchanged (UserError when the timestep does not divide the WBC period)."""
    s = settings or load_sim_settings()
    if rates.wbc_hz is None:
        return s
    n = 1.0 / (s.timestep * rates.wbc_hz)
    if abs(n - round(n)) > 1e-9 or round(n) < 1:
        raise UserError(f"--wbc-rate {rates.wbc_hz}: sim.toml's physics timestep {s.timestep} s does not divide "
                        "its period")
    return replace(s, control_rate_hz=float(rates.wbc_hz))


def apply_rates(comp: Component, rates: Rates) -> Component:
    """Set a control component's rate and, above ``state_hz``, its lockstep schedule (:class:`Component`):
    estimation and the high level step every ``rates.every`` driver ticks; the low level steps every driver tick,
    on the driver's ``joints`` (its clock) and the latest state and plan, and in lockstep waits at a state tick for
    the plan of that tick (``sync``). ``rates.wbc_hz`` None: the component is left as it is."""
    if rates.wbc_hz is None:
        return comp
    if comp.name == "low_level":
        comp.rate_hz = float(rates.wbc_hz)
        if rates.every > 1:
            comp.inputs, comp.trigger = ("joints", *comp.inputs), "joints"
            comp.sync = ("plan", rates.every)
    else:
        comp.rate_hz, comp.every = float(rates.state_hz), rates.every
    return comp


def make_component(name: str, robot: RobotConfig, gait: str = "walk", deadline_s: float = 0.010,
                   corrupt: list[tuple[float, float]] | None = None, rates: Rates | None = None) -> Component:
    """Build one control component by name (imports lazily: each process loads only what it runs).
    ``corrupt``: windows ``(t, duration)`` in which its outputs are NaN (fault injection); ``rates``: see
    :func:`apply_rates` (None: the default stack)."""
    if rates is not None and rates.wbc_hz is not None:
        return apply_rates(make_component(name, robot, gait, deadline_s, corrupt), rates)
    if corrupt:
        from bruce.threads.faults import OutputCorruptor

        return OutputCorruptor(make_component(name, robot, gait, deadline_s), corrupt)
    if name == "estimation":
        from bruce.threads.estimation import EstimationComponent

        return EstimationComponent(robot, gait)
    if name == "high_level":
        from bruce.threads.high_level import HighLevelComponent

        return HighLevelComponent(robot, gait)
    if name == "low_level":
        from bruce.threads.low_level import LowLevelComponent

        return LowLevelComponent(robot, deadline_s)
    raise ValueError(f"unknown component {name!r} (known: {', '.join(PIPELINE)})")
