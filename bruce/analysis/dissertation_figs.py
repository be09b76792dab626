"""Figure data and plots of the dissertation's chapters 2 and 3 that need no simulator: fig. 2.8 (the open-loop LIP
walking pattern), fig. 3.3 (the nominal initial DCM offset b_x against v_x, T_s and T_f), fig. 3.4 (nominal gait
patterns for several stance durations) and fig. 3.5 (the gait viability condition: next-footstep region and DCM
viability kernel). Fig. 3.7 (the reduced-order push, N = 1, 2, 3) is :func:`bruce.analysis.rom_plot.plot_push_rows`.

Every number is computed by the controllers' own code: :func:`bruce.control.lip_pattern.lip_pattern` (2.152-2.165),
:func:`bruce.control.dcm.nominal.nominal_gait` (3.51-3.73), :mod:`bruce.control.dcm.lip` (3.23-3.41) and
:func:`bruce.control.dcm.viability.viability_kernel` (3.74-3.92). Frames: fig. 2.8 in the pattern (world) frame, the
others in the robot (heading) frame, x forward, y left; SI units. The plots are matplotlib (Agg), written to a file,
never shown; ``bruce rom fig28|fig33|fig34|fig35|fig37`` runs them.
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from bruce.control.dcm.lip import dcm, flight_step, lip_step
from bruce.control.dcm.nominal import nominal_gait, nominal_state
from bruce.control.dcm.params import GaitParams
from bruce.control.dcm.viability import viability_kernel
from bruce.control.lip_pattern import LipPattern, lip_pattern

_LEFT, _RIGHT = "tab:orange", "tab:green"


def _mpl():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finish(plt, fig, path: str, title: str | None = None) -> None:
    """Every figure's ending: the suptitle (if any), the layout, the file (PNG/PDF/SVG by extension), closed."""
    if title is not None:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ----------------------------------------------------------------------------------------------------- fig. 2.8
def openloop_walk(vx: float, yaw_rate: float, omega: float, d: float, T_s: float, T_d: float, n_steps: int,
                  dt: float = 0.005) -> tuple[LipPattern, np.ndarray, np.ndarray]:
    """The open-loop LIP pattern of fig. 2.8: ``n_steps`` equal body changes ``(vx T, 0, yaw_rate T)``,
    ``T = T_s + T_d``; returns the pattern and its CoM samples ``(t, x(t))``, ``x = [c_x, c_y, cd_x, cd_y]``."""
    T = T_s + T_d
    pat = lip_pattern(np.tile([vx * T, 0.0, yaw_rate * T], (n_steps, 1)), d, omega, T_s, T_d)
    t, x = pat.sample(dt)
    return pat, t, x


def openloop_summary(pat: LipPattern, t: np.ndarray, x: np.ndarray) -> dict[str, Any]:
    """JSON-ready numbers of :func:`openloop_walk`: duration, end pose, path length, CoM speed extremes."""
    speed = np.linalg.norm(x[:, 2:], axis=1)
    return {"steps": int(pat.u_ref.shape[0]), "duration_s": float(t[-1]), "omega": pat.omega,
            "final_body": [float(v) for v in pat.body[-1]],
            "com_path_m": float(np.sum(np.linalg.norm(np.diff(x[:, :2], axis=0), axis=1))),
            "mean_com_speed": float(np.mean(speed)), "max_com_speed": float(np.max(speed)),
            "com_start": [float(v) for v in x[0, :2]], "com_end": [float(v) for v in x[-1, :2]],
            "u0": [float(v) for v in pat.u0], "uN": [float(v) for v in pat.uN]}


def plot_openloop(pat: LipPattern, t: np.ndarray, x: np.ndarray, path: str, title: str = "") -> None:
    """Fig. 2.8: (a) CoM path, body references with their heading, footholds and CoPs in the plane; (b) CoM and
    body-reference positions over time."""
    plt = _mpl()
    fig, axs = plt.subplots(1, 2, figsize=(13, 5), gridspec_kw={"width_ratios": [1.2, 1]})
    ax = axs[0]
    ax.plot(x[:, 0], x[:, 1], "b", lw=1.5, label="CoM")
    ax.plot(pat.foot_l[:, 0], pat.foot_l[:, 1], "o", mfc="none", color=_LEFT, label="left footholds")
    ax.plot(pat.foot_r[:, 0], pat.foot_r[:, 1], "o", mfc="none", color=_RIGHT, label="right footholds")
    ax.plot(pat.u_ref[:, 0], pat.u_ref[:, 1], "k.", ms=4, label="CoP u_k (single stance)")
    ax.plot([pat.u0[0], pat.uN[0]], [pat.u0[1], pat.uN[1]], "kx", label="CoP u_0, u_N (double stance)")
    b = pat.body
    ax.quiver(b[:, 0], b[:, 1], np.cos(b[:, 2]), np.sin(b[:, 2]), color="0.5", scale=30, width=0.003,
              label="body reference, heading")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("(a) plane")
    ax = axs[1]
    ax.plot(t, x[:, 0], label="CoM x")
    ax.plot(t, x[:, 1], label="CoM y")
    ax.plot(t, x[:, 2], "--", lw=0.8, label="CoM vx")
    ax.plot(t, x[:, 3], "--", lw=0.8, label="CoM vy")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("[m], [m/s]")
    ax.legend(fontsize=7)
    ax.set_title("(b) CoM over time")
    _finish(plt, fig, path, title)


# ----------------------------------------------------------------------------------------------------- fig. 3.3
def bx_grid(omega: float, T_s: Sequence[float] | np.ndarray, T_f: Sequence[float] | np.ndarray,
            vx: float) -> np.ndarray:
    """Nominal initial DCM offset b_x [m] (3.58, via :func:`nominal_gait`), shape ``(len(T_f), len(T_s))``, for the
    average forward velocity ``vx`` [m/s] (d_x = 0: both cycles have the same b_x)."""
    out = np.empty((len(T_f), len(T_s)))
    for i, tf in enumerate(T_f):
        for j, ts in enumerate(T_s):
            out[i, j] = nominal_gait(omega, float(ts), float(tf), vx, 0.0, 0.0).b["l"][0]
    return out


def plot_bx(omega: float, T_s: np.ndarray, T_f: np.ndarray, vxs: Sequence[float], path: str, title: str = "") -> None:
    """Fig. 3.3: (a) b_x against T_s without flight, one curve per v_x; (b) b_x over (T_s, T_f), one surface
    ("layer") per v_x."""
    plt = _mpl()
    fig = plt.figure(figsize=(13, 5))
    ax = fig.add_subplot(1, 2, 1)
    for k, vx in enumerate(vxs):
        ax.plot(T_s, bx_grid(omega, T_s, [0.0], vx)[0], color=f"C{k}", label=f"v_x = {vx:g} m/s")
    ax.set_xlabel("T_s [s]")
    ax.set_ylabel("b_x [m]")
    ax.legend(fontsize=8)
    ax.set_title("(a) without flight (T_f = 0)")
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    S, F = np.meshgrid(T_s, T_f)
    for k, vx in enumerate(vxs):
        ax.plot_surface(S, F, bx_grid(omega, T_s, T_f, vx), color=f"C{k}", alpha=0.6, label=f"v_x = {vx:g} m/s")
    ax.set_xlabel("T_s [s]")
    ax.set_ylabel("T_f [s]")
    ax.set_zlabel("b_x [m]")
    ax.legend(fontsize=8)
    ax.set_title("(b) with flight")
    _finish(plt, fig, path, title)


# ----------------------------------------------------------------------------------------------------- fig. 3.4
def nominal_walk(omega: float, T_s: float, T_f: float, vx: float, vy: float, d_y: float, duration: float,
                 dt: float = 0.005) -> dict[str, np.ndarray]:
    """The nominal periodic gait propagated by the LIP/ballistic models: start in right stance on ``(0, -d_y/2)`` on
    the nominal state (3.53, 3.64), lift off at ``T_s``, land after ``T_f`` on the nominal foothold ``p + L[leg]``.
    Returns ``t``, ``c``, ``cd``, ``xi`` (rows every ``dt``), ``feet`` (stance feet in order) and ``legs`` (their legs
    as ``"r"``/``"l"``), ``b_touchdown`` (DCM offset at each touchdown)."""
    nom = nominal_gait(omega, T_s, T_f, vx, vy, d_y)
    leg, p = "r", np.array([0.0, -d_y / 2.0])
    c, cd = nominal_state(nom, leg, p)
    ts, cs, cds = [], [], []
    feet, legs, b_td = [p.copy()], [leg], []
    t0 = 0.0
    n_s, n_f = max(int(round(T_s / dt)), 1), int(round(T_f / dt))
    while t0 < duration - 1e-12:
        for i in range(n_s):
            ci, cdi = lip_step(c, cd, p, omega, T_s * i / n_s)
            ts.append(t0 + T_s * i / n_s)
            cs.append(ci)
            cds.append(cdi)
        c, cd = lip_step(c, cd, p, omega, T_s)
        for i in range(n_f):
            ci, cdi = flight_step(c, cd, T_f * i / n_f)
            ts.append(t0 + T_s + T_f * i / n_f)
            cs.append(ci)
            cds.append(cdi)
        c, cd = flight_step(c, cd, T_f)
        p = p + nom.L[leg]
        leg = "l" if leg == "r" else "r"
        feet.append(p.copy())
        legs.append(leg)
        b_td.append(dcm(c, cd, omega) - p)
        t0 += T_s + T_f
    ts.append(t0)
    cs.append(c)
    cds.append(cd)
    C, CD = np.array(cs), np.array(cds)
    return {"t": np.array(ts), "c": C, "cd": CD, "xi": C + CD / omega, "feet": np.array(feet),
            "legs": np.array(legs), "b_touchdown": np.array(b_td)}


def lateral_sway(walk: dict[str, np.ndarray]) -> float:
    """Peak-to-peak lateral CoM excursion [m] of a :func:`nominal_walk` (the sway fig. 3.4 shows growing with T_s)."""
    return float(np.ptp(walk["c"][:, 1]))


def plot_nominal_walks(walks: dict[float, dict[str, np.ndarray]], path: str, title: str = "") -> None:
    """Fig. 3.4: one row per stance duration T_s, CoM and DCM paths in the plane with the footholds."""
    plt = _mpl()
    fig, axs = plt.subplots(len(walks), 1, figsize=(11, 1.9 * len(walks) + 0.8), sharex=True, squeeze=False)
    for ax, (T_s, w) in zip(axs[:, 0], walks.items()):
        ax.plot(w["c"][:, 0], w["c"][:, 1], "b", label="CoM")
        ax.plot(w["xi"][:, 0], w["xi"][:, 1], "--", color="tab:purple", lw=0.8, label="DCM")
        for leg, col, name in (("l", _LEFT, "left foot"), ("r", _RIGHT, "right foot")):
            f = w["feet"][w["legs"] == leg]
            ax.plot(f[:, 0], f[:, 1], "s", color=col, ms=5, label=name)
        ax.set_ylabel("y [m]")
        ax.set_title(f"T_s = {T_s:g} s: lateral CoM sway {100 * lateral_sway(w):.1f} cm", fontsize=9)
        ax.grid(alpha=0.3)
    axs[0, 0].legend(fontsize=7, loc="upper left", ncol=4)
    axs[-1, 0].set_xlabel("x [m]")
    _finish(plt, fig, path, title)


# ----------------------------------------------------------------------------------------------------- fig. 3.5
def viability_picture(params: GaitParams, velocity: tuple[float, float], fixed_timing: bool = False,
                      dt: float = 0.005) -> dict[str, Any]:
    """Fig. 3.5 for a nominal LEFT stance cycle of ``params`` at ``velocity`` [m/s] with the left foot ``p_0`` at
    ``(0, d_y/2)``: the next (right) footstep region ``p_0 + [L_min, L_max]`` (3.96), the DCM viability kernel
    (:func:`viability_kernel`, eta at ``T_s_min``, or the nominal ``T_s`` with ``fixed_timing``), the nominal DCM
    path through the stance and flight and ``xi_T`` at the next touchdown, the nominal next foothold ``p_1``; ``viable``
    says whether ``xi_T`` lies in the kernel."""
    om = params.omega
    nom = nominal_gait(om, params.T_s, params.T_f, velocity[0], velocity[1], params.d_y, params.d_x)
    p0 = np.array([0.0, params.d_y / 2.0])
    c, cd = nominal_state(nom, "l", p0)
    n_s, n_f = max(int(round(params.T_s / dt)), 1), int(round(params.T_f / dt))
    xs = [dcm(*lip_step(c, cd, p0, om, params.T_s * i / n_s), om) for i in range(n_s + 1)]
    c1, cd1 = lip_step(c, cd, p0, om, params.T_s)
    xs += [dcm(*flight_step(c1, cd1, params.T_f * i / n_f), om) for i in range(1, n_f + 1)]
    xi_T = xs[-1]
    Ts = params.T_s if fixed_timing else params.T_s_min
    klo, khi = viability_kernel(om, Ts, "l", params.L_x, params.L_y_left, params.L_y_right)
    rlo = p0 + np.array([params.L_x[0], params.L_y_left[0]])
    rhi = p0 + np.array([params.L_x[1], params.L_y_left[1]])
    return {"p0": p0, "p1": p0 + nom.L["l"], "region": (rlo, rhi), "kernel": (p0 + klo, p0 + khi),
            "xi_path": np.array(xs), "xi_T": xi_T, "T_s_kernel": Ts,
            "viable": bool(np.all(xi_T >= p0 + klo) and np.all(xi_T <= p0 + khi))}


def plot_viability(pic: dict[str, Any], path: str, title: str = "") -> None:
    """Fig. 3.5: the green next-footstep region, the gray DCM viability kernel, the left foot p_0, the nominal DCM
    path and xi_T."""
    from matplotlib.patches import Rectangle

    plt = _mpl()
    fig, ax = plt.subplots(figsize=(11, 5))
    klo, khi = pic["kernel"]
    rlo, rhi = pic["region"]
    ax.add_patch(Rectangle(tuple(klo), *(khi - klo), color="0.6", alpha=0.4, label="DCM viability kernel"))
    ax.add_patch(Rectangle(tuple(rlo), *(rhi - rlo), color="tab:green", alpha=0.45, label="next footstep region"))
    ax.plot(*pic["p0"], "s", color=_LEFT, ms=9, label="p_0 (left stance foot)")
    ax.plot(*pic["p1"], "s", color=_RIGHT, ms=9, mfc="none", label="p_1 (nominal next foothold)")
    ax.plot(pic["xi_path"][:, 0], pic["xi_path"][:, 1], "--", color="tab:purple", label="nominal DCM")
    ax.plot(*pic["xi_T"], "*", color="tab:purple", ms=12, label="xi_T (next touchdown)")
    ax.set_xlim(min(klo[0], rlo[0]) - 0.1, max(khi[0], rhi[0]) + 0.1)
    ax.set_ylim(min(klo[1], rlo[1]) - 0.1, max(khi[1], rhi[1], pic["p0"][1]) + 0.1)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0))
    ax.set_title(title or ("viable" if pic["viable"] else "not viable"), fontsize=10)
    _finish(plt, fig, path)


def round_floats(v: Any, nd: int = 6) -> Any:
    """Arrays/tuples/floats to JSON-ready rounded lists (the CLI's result objects)."""
    if isinstance(v, dict):
        return {k: round_floats(x, nd) for k, x in v.items()}
    if isinstance(v, (list, tuple, np.ndarray)):
        return [round_floats(x, nd) for x in (v.tolist() if isinstance(v, np.ndarray) else v)]
    if isinstance(v, (bool, np.bool_)):
        return bool(v)
    if isinstance(v, (float, np.floating)):
        return round(float(v), nd) if math.isfinite(v) else None
    return v
