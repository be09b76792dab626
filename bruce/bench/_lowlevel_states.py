"""Recorded closed-loop states for the estimator and WBC benchmarks (private helper of ``bench wbc|estimator``).

:func:`record_walking` (the default): the full stack's inline runner (``bruce sim --scenario walk``: stand, then walk
at 0.3 m/s), recording what the estimation and low-level components pass to :meth:`Estimator.step` and
:meth:`WholeBodyController.step` every tick. (Not the push scenario: a run that falls would fill the record with
cheap damping ticks; the benchmark reports the recorded phases and any safety stop.)

:func:`record` (``--states step``, also the fallback if the stack is unavailable): a MuJoCo run of the inline loop (driver -> Estimator -> WholeBodyController): CoM shifts in double stance, steps in
place alternating right and left (0.25 s of single stance each, the swing ankle lifted 2 cm), and 5 N torso pushes.
Every control tick records the raw sensor inputs of the estimator and the (estimate, references) pair the controller
saw.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np

from bruce.enums import Phase
from bruce.sim.scenario import scenario, with_overrides
from bruce.sim.settings import load_sim_settings
from bruce.threads.stack import PIPELINE, make_component


@dataclass
class Tick:
    t: float
    acc: np.ndarray
    gyr: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    contacts: np.ndarray
    phase: int
    est: object          # EstimatorOutput (a copy)
    ref: object          # WbcReferences (a copy)


def _smooth(s: float) -> float:
    s = min(max(s, 0.0), 1.0)
    return s * s * (3 - 2 * s)


def record(robot, seconds: float = 25.0) -> list[Tick]:
    """Run the scenario for ``seconds`` of simulated time; one :class:`Tick` per 2 ms control tick."""
    from bruce.control.estimator import Estimator, load_estimator_params
    from bruce.control.wbc import WbcReferences, WholeBodyController, load_wbc_params
    from bruce.sim.driver import MujocoDriver, Push

    pushes = tuple(Push(t=2.05 + 5.0 * k, force=5.0, angle_deg=90.0 * k, duration=0.1) for k in range(int(seconds / 5)))
    drv = MujocoDriver(robot, load_sim_settings(), pushes=pushes)
    est, wbc = Estimator(robot, load_estimator_params()), WholeBodyController(robot, load_wbc_params())
    ticks: list[Tick] = []
    ref = ref0 = None
    cycle = 2.5                       # s per step in place: shift 0.8, settle 0.4, single stance 0.25, back 0.55,
    t_ss, d_ss = 1.2, 0.25            # rest 0.5
    n = int(round(seconds / drv.settings.control_dt))
    for _ in range(n):
        t = drv.t
        q, dq, _tau = drv.read_joints()
        acc, gyr, con = drv.read_sense()
        phase = int(Phase.DOUBLE) if ref is None else int(ref.phase)
        o = est.step(t, acc, gyr, q, dq, con, phase_hint=phase)
        if ref is None:
            ref, ref0 = WbcReferences.hold(o), WbcReferences.hold(o)
            mids = o.p_wm.copy()
            k_prev = 0
        k, tc = divmod(t, cycle)
        if int(k) != k_prev:          # a new cycle starts from where the feet are now (estimator frame)
            k_prev = int(k)
            mids[:] = o.p_wm
            ref0.p_ankle[:] = o.p_wa
            ref0.p_com[:2] = mids.mean(axis=0)[:2]
        leg = int(k) % 2                               # stance leg of this cycle: 0 right, 1 left
        sw = 1 - leg
        target = 0.3 * ref0.p_com[:2] + 0.7 * mids[leg, :2]
        ref.phase = int(Phase.DOUBLE)
        ref.p_ankle[:] = ref0.p_ankle
        ref.v_ankle[:] = 0.0
        if tc < t_ss:
            s = _smooth(tc / 0.8)
            ref.p_com[:2] = (1 - s) * ref0.p_com[:2] + s * target
        elif tc < t_ss + d_ss:
            ref.phase = int(Phase.LEFT_STANCE if leg == 1 else Phase.RIGHT_STANCE)
            ph = np.pi * (tc - t_ss) / d_ss
            ref.p_ankle[sw, 2] = ref0.p_ankle[sw, 2] + 0.02 * np.sin(ph) ** 2
            ref.v_ankle[sw, 2] = 0.02 * np.sin(2 * ph) * np.pi / d_ss
            ref.p_com[:2] = target
        else:
            b = _smooth((tc - t_ss - d_ss) / 0.55)
            ref.p_com[:2] = (1 - b) * target + b * ref0.p_com[:2]
        c = wbc.step(t, o, ref)
        ticks.append(Tick(t, acc, gyr, q, dq, con.copy(), phase, copy.deepcopy(o), copy.deepcopy(ref)))
        t_ns = int(round(t * 1e9))
        drv.command(c, written_ns=t_ns, now_ns=t_ns)
        drv.step()
    return ticks


def record_walking(robot, seconds: float = 25.0) -> list[Tick]:
    """Walking states from the full inline stack (see the module docstring)."""
    from bruce.threads.inline import run_inline
    from bruce.threads.sim_driver import SimDriverComponent

    settings = load_sim_settings()
    sc = with_overrides(scenario("walk"), duration=seconds)
    drv = SimDriverComponent(robot, settings, sc)
    comps = {n: make_component(n, robot) for n in PIPELINE}
    est, wbc = comps["estimation"].est, comps["low_level"].wbc
    sensed: list[tuple] = []
    ticks: list[Tick] = []
    est_step, wbc_step = est.step, wbc.step

    def est_rec(t, acc, gyr, q, dq, con, phase_hint=None):
        sensed.append((float(t), np.array(acc, float), np.array(gyr, float), np.array(q, float),
                       np.array(dq, float), np.array(con, bool), phase_hint))
        return est_step(t, acc, gyr, q, dq, con, phase_hint=phase_hint)

    def wbc_rec(t, st, ref):
        s = sensed[-1] if sensed else (t, np.zeros(3), np.zeros(3), np.zeros(10), np.zeros(10),
                                        np.zeros(4, bool), None)
        ticks.append(Tick(s[0], s[1], s[2], s[3], s[4], s[5], s[6], copy.deepcopy(st), copy.deepcopy(ref)))
        return wbc_step(t, st, ref)

    est.step = est_rec
    wbc.step = wbc_rec
    run_inline(drv, [comps[n] for n in PIPELINE], int(round(seconds / settings.control_dt)))
    return ticks


def record_states(robot, seconds: float, source: str) -> tuple[list[Tick], str]:
    """``(ticks, source_used)`` for ``source`` "walk" (falls back to "step" if the stack cannot run) or "step"."""
    if source == "walk":
        try:
            return record_walking(robot, seconds), "walk (bruce sim --scenario walk, inline runner)"
        except (ImportError, AttributeError, KeyError) as e:     # stack not available: say so in the output
            return record(robot, seconds), f"step (walking stack unavailable: {e})"
    return record(robot, seconds), "step (steps in place, CoM shifts, 5 N pushes)"


def time_cpu(fn, n: int, setup) -> dict[str, float]:
    """``{"cpu_p50_us", "cpu_p99_us"}``: the same calls timed with the thread CPU clock (``time.thread_time_ns``),
    which does not count time the thread spent preempted (the shared 2-core machine's noise)."""
    import time

    tt = time.thread_time_ns
    out = np.empty(n, dtype=np.int64)
    for i in range(n):
        setup(i)
        t0 = tt()
        fn()
        out[i] = tt() - t0
    return {"cpu_p50_us": float(np.percentile(out, 50) / 1e3), "cpu_p99_us": float(np.percentile(out, 99) / 1e3)}


def describe(ticks: list[Tick]) -> dict[str, object]:
    """Phase counts of the recorded references and the recorded estimator tilt (to show what was timed)."""
    phases = np.bincount([int(k.ref.phase) for k in ticks], minlength=4)
    tilt = [float(np.degrees(np.arccos(np.clip(k.est.R_wb[2, 2], -1.0, 1.0)))) for k in ticks]
    return {"phase_ticks": {"double": int(phases[0]), "right_stance": int(phases[1]), "left_stance": int(phases[2]),
                            "flight": int(phases[3])}, "max_tilt_deg": max(tilt) if tilt else 0.0}


def add_state_arguments(p) -> None:
    """The options of the benchmarks that replay recorded low-level states (bench wbc, bench estimator)."""
    p.add_argument("--seconds", type=float, default=25.0, help="simulated seconds to record (default 25 = 12500 "
                   "ticks)")
    p.add_argument("--states", choices=("walk", "step"), default="walk",
                   help="recorded states: walk = the full stack walking at 0.3 m/s (default); step = steps in "
                   "place, CoM shifts and 5 N pushes with the estimator + WBC alone")
