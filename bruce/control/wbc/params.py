"""Parameters of the whole-body controller, parsed from ``config/wbc.toml``.

The QP's task rows have a fixed layout (:data:`ROWS`); per phase the config gives a weight, P gain and D gain for
every row, and the normal-force bounds of the four contact points follow from the phase's stance legs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bruce.config import RobotConfig, check_keys, load_toml, number
from bruce.control.contact import stance_legs
from bruce.control.gaits import GAIT_NAMES, gait_id
from bruce.enums import Phase
from bruce.errors import ConfigError

ROWS: dict[str, slice] = {
    "angular_momentum": slice(0, 3),    # world axes, about the CoM
    "linear_momentum": slice(3, 6),     # world axes
    "torso": slice(6, 9),               # world axes
    "contact_r": slice(9, 15),          # toe_r (3), heel_r (3), world
    "contact_l": slice(15, 21),         # toe_l (3), heel_l (3), world
    "swing_pos_r": slice(21, 24),       # ankle centre, world
    "swing_pos_l": slice(24, 27),
    "swing_ori_r": slice(27, 30),       # foot frame (x roll unused)
    "swing_ori_l": slice(30, 33),
}
"""Task rows of the stacked task Jacobian (33 x 16)."""
N_ROWS = 33

PHASE_KEYS = {Phase.DOUBLE: "double", Phase.RIGHT_STANCE: "right_stance", Phase.LEFT_STANCE: "left_stance",
              Phase.FLIGHT: "flight"}


@dataclass(frozen=True)
class PhaseTable:
    """Row weights/gains (33 each), contact normal-force bounds (4) and friction coefficient of one phase."""

    w: np.ndarray
    kp: np.ndarray
    kd: np.ndarray
    fz_min: np.ndarray
    fz_max: np.ndarray
    mu: float = 0.5


@dataclass(frozen=True)
class WbcParams:
    """Everything in ``config/wbc.toml`` (see the comments there), validated."""

    mu: float
    mu_single: float
    fz_min: float
    fz_max: float
    w_qdd: float
    w_f: float
    osqp: dict[str, Any]
    residual_check: float
    gate_contacts: bool
    ramp_s: float
    torque_margin: float
    max_solver_fail_hold: int
    fallback_kd: float
    swing_ik: bool
    tilt_max_deg: float
    tilt_time_s: float
    no_contact_time_s: float
    stance_kp: np.ndarray
    stance_kd: np.ndarray
    swing_kp: np.ndarray
    swing_kd: np.ndarray
    phases: dict[int, PhaseTable]
    gait_phases: dict[int, dict[int, PhaseTable]] = field(default_factory=dict)
    """Per-gait tables (``[gait.<name>.phase.<phase>]`` in wbc.toml), keyed by gait id then phase; a phase a gait
    does not override uses :attr:`phases`."""

    def table(self, gait: int, phase: int) -> PhaseTable:
        """The table of ``phase`` for gait id ``gait`` (:func:`bruce.control.gaits.gait_id`; 0 = the base tables)."""
        tab = self.gait_phases.get(gait, {}).get(phase)
        return self.phases[phase] if tab is None else tab


def _vec3(d: dict[str, Any], key: str, where: str, default: bool = False) -> np.ndarray:
    if key not in d:
        if default:
            return np.zeros(3)
        raise ConfigError(f"wbc.toml {where}: missing '{key}'")
    v = np.asarray(d[key], float)
    if v.shape != (3,) or not np.all(np.isfinite(v)) or np.any(v < 0):
        raise ConfigError(f"wbc.toml {where}.{key}: expected 3 finite numbers >= 0, got {d[key]!r}")
    return v


def _phase_table(d: dict[str, Any], phase: Phase, mu: float, fz_min: float, fz_max: float) -> PhaseTable:
    where = f"phase.{PHASE_KEYS[phase]}"
    w, kp, kd = np.zeros(N_ROWS), np.zeros(N_ROWS), np.zeros(N_ROWS)
    for task, rows in ROWS.items():
        if task not in d:
            raise ConfigError(f"wbc.toml {where}: missing task '{task}'")
        t = d[task]
        if task.startswith("contact"):
            w[rows] = np.tile(_vec3(t, "w", f"{where}.{task}"), 2)
            continue
        w[rows] = _vec3(t, "w", f"{where}.{task}")
        kp[rows] = _vec3(t, "kp", f"{where}.{task}", default=(task == "angular_momentum"))
        kd[rows] = _vec3(t, "kd", f"{where}.{task}")
    sr, sl = stance_legs(phase)
    active = np.array([sr, sr, sl, sl], dtype=float)
    return PhaseTable(w, kp, kd, active * fz_min, active * fz_max, mu)


def _phase_mu(phase: Phase, mu: float, mu_single: float) -> float:
    """The friction coefficient of a phase: ``friction_mu_single`` in single stance, ``friction_mu`` otherwise."""
    return mu_single if phase in (Phase.RIGHT_STANCE, Phase.LEFT_STANCE) else mu


def _gait_tables(d: dict[str, Any], mu: float, mu_single: float, fz_min: float,
                 fz_max: float) -> dict[int, dict[int, PhaseTable]]:
    """``[gait.<name>.phase.<phase>]``: for that gait only, the keys given there (``w``, ``kp``, ``kd`` of a task)
    replace the base phase table's; everything else is the base table."""
    keys = {v: k for k, v in PHASE_KEYS.items()}
    out: dict[int, dict[int, PhaseTable]] = {}
    for name, g in dict(d.get("gait", {})).items():
        if name not in GAIT_NAMES:
            raise ConfigError(f"wbc.toml [gait.{name}]: unknown gait (known: {', '.join(GAIT_NAMES)})")
        bad = sorted(set(g) - {"phase"}) + sorted(set(g.get("phase", {})) - set(keys))
        if bad:
            raise ConfigError(f"wbc.toml [gait.{name}]: unknown keys {', '.join(bad)}")
        tabs = {}
        for key, over in g.get("phase", {}).items():
            ph = keys[key]
            unknown = sorted(set(over) - set(ROWS))
            if unknown:
                raise ConfigError(f"wbc.toml [gait.{name}.phase.{key}]: unknown tasks {', '.join(unknown)}")
            merged = {task: dict(v) for task, v in d["phase"][key].items()}
            for task, v in over.items():         # only the keys given (w, kp, kd) replace the base task's
                merged[task].update(v)
            tabs[int(ph)] = _phase_table(merged, ph, _phase_mu(ph, mu, mu_single), fz_min, fz_max)
        out[gait_id(name)] = tabs
    return out


WBC_TABLES: dict[str, dict[str, tuple[float, float] | None]] = {
    "qp": {"friction_mu": (0.0, 5.0), "friction_mu_single": (0.0, 5.0), "fz_min": (0.0, 1000.0),
           "fz_max": (0.0, 1000.0), "w_qdd": (0.0, 1e6), "w_f": (0.0, 1e6), "eps_abs": (0.0, 1.0),
           "eps_rel": (0.0, 1.0), "max_iter": (1, 1_000_000), "adaptive_rho_interval": (0, 1_000_000),
           "scaling": (0, 100), "check_termination": (0, 1_000_000), "gate_contacts": None,
           "residual_check": (0.0, 1e6)},
    "transition": {"ramp_s": (0.0, 1.0)},
    "output": {"torque_margin": (0.0, 100.0), "max_solver_fail_hold": (0, 100_000), "fallback_kd": (0.0, 100.0),
               "swing_ik": None},
    "safety": {"tilt_max_deg": (0.0, 180.0), "tilt_time_s": (0.0, 10.0), "no_contact_time_s": (0.0, 10.0)},
    "pd": {"stance_kp": None, "stance_kd": None, "swing_kp": None, "swing_kd": None},
}
"""The flat tables of ``config/wbc.toml`` with each key's accepted range (None: checked where it is read: the
5-vectors, the flags). ``[phase.*]`` and ``[gait.*]`` are checked by their own parsers (tasks, w/kp/kd)."""


def check_wbc_table(d: Any, where: str = "wbc.toml") -> None:
    """Unknown tables/keys and out-of-range numbers of ``config/wbc.toml``: ConfigError naming the file and the
    key, one line (#19)."""
    check_keys(d, (*WBC_TABLES, "phase", "gait"), where)
    for table, keys in WBC_TABLES.items():
        if table not in d:
            continue
        t = check_keys(d[table], tuple(keys), f"{where} [{table}]")
        for k, rng in keys.items():
            if rng is not None and k in t:
                number(t, k, f"{where} [{table}]", lo=rng[0], hi=rng[1], integer=isinstance(rng[0], int))
        for k in ("gate_contacts", "swing_ik"):
            if k in keys and not isinstance(t.get(k, False), bool):
                raise ConfigError(f"{where} [{table}].{k}: must be true or false, got {t[k]!r}")
    phases = check_keys(d.get("phase", {}), tuple(PHASE_KEYS.values()), f"{where} [phase]")
    for key, tasks in phases.items():
        for task, t in check_keys(tasks, tuple(ROWS), f"{where} [phase.{key}]").items():
            check_keys(t, ("w", "kp", "kd"), f"{where} [phase.{key}].{task}")
    for name, g in dict(d.get("gait", {})).items():
        for key, over in dict(dict(g).get("phase", {})).items():
            for task, t in dict(over).items():
                check_keys(t, ("w", "kp", "kd"), f"{where} [gait.{name}.phase.{key}].{task}")


def parse_wbc_params(d: dict[str, Any]) -> WbcParams:
    check_wbc_table(d)
    try:
        qp, tr, out, saf, pd = d["qp"], d["transition"], d["output"], d["safety"], d["pd"]
        mu, fz_min, fz_max = float(qp["friction_mu"]), float(qp["fz_min"]), float(qp["fz_max"])
        mu_single = float(qp.get("friction_mu_single", mu))   # single-stance phases (one foot carries all)
        osqp_settings = dict(eps_abs=float(qp["eps_abs"]), eps_rel=float(qp["eps_rel"]),
                             max_iter=int(qp["max_iter"]), adaptive_rho_interval=int(qp["adaptive_rho_interval"]),
                             scaling=int(qp["scaling"]), check_termination=int(qp["check_termination"]))
        gains = {k: np.asarray(pd[k], float) for k in ("stance_kp", "stance_kd", "swing_kp", "swing_kd")}
        phases = {int(ph): _phase_table(d["phase"][key], ph, _phase_mu(ph, mu, mu_single), fz_min, fz_max)
                  for ph, key in PHASE_KEYS.items()}
        gait_phases = _gait_tables(d, mu, mu_single, fz_min, fz_max)
        p = WbcParams(mu=mu, mu_single=mu_single, fz_min=fz_min, fz_max=fz_max, w_qdd=float(qp["w_qdd"]), w_f=float(qp["w_f"]),
                      osqp=osqp_settings, residual_check=float(qp["residual_check"]),
                      gate_contacts=bool(qp["gate_contacts"]), ramp_s=float(tr["ramp_s"]),
                      torque_margin=float(out["torque_margin"]),
                      max_solver_fail_hold=int(out["max_solver_fail_hold"]), fallback_kd=float(out["fallback_kd"]),
                      swing_ik=bool(out["swing_ik"]), tilt_max_deg=float(saf["tilt_max_deg"]),
                      tilt_time_s=float(saf["tilt_time_s"]), no_contact_time_s=float(saf["no_contact_time_s"]),
                      phases=phases, gait_phases=gait_phases, **gains)
    except KeyError as e:
        raise ConfigError(f"wbc.toml: missing section or key {e}") from None
    except (TypeError, ValueError) as e:
        raise ConfigError(f"wbc.toml: bad value: {e}") from None
    if not (0 < p.mu and 0 < p.mu_single and 0 <= p.fz_min <= p.fz_max and p.w_qdd > 0 and p.w_f > 0 and p.ramp_s >= 0):
        raise ConfigError("wbc.toml: need mu > 0, 0 <= fz_min <= fz_max, w_qdd > 0, w_f > 0, ramp_s >= 0")
    for k in ("stance_kp", "stance_kd", "swing_kp", "swing_kd"):
        v = getattr(p, k)
        if v.shape != (5,) or np.any(v < 0) or not np.all(np.isfinite(v)):
            raise ConfigError(f"wbc.toml pd.{k}: expected 5 finite numbers >= 0")
    return p


def load_wbc_params(path: str | None = None) -> WbcParams:
    """Parse ``config/wbc.toml`` (or ``path``)."""
    return parse_wbc_params(load_toml(path or "wbc"))


def torque_limit(robot: RobotConfig, params: WbcParams) -> float:
    """Actuator torque clamp [N m] (applied to the actuator torques kappa, not the joint torques): the actuator peak
    torque, the current clamp (Kt * iq_clamp) and the margin."""
    a = robot.actuators
    return min(a.torque_max, a.torque_constant * a.iq_clamp) - params.torque_margin
