"""``bruce view``: a viser web page showing the robot from the blackboard (live) or from a recording (replay).

Scene (world frame, z up, metres): BRUCE's primitives at the estimated pose (``state.p_wb``, ``state.R_wb`` and the
DH angles in ``state.q_model``) with the arms at the measured angles ``arms.q`` (at the held posture ``[arms] hold``
while there is no ``arms`` segment, e.g. with lumped arms), the CoM (orange) and its ground projection, the DCM
(blue), the toe and heel contact points (green in contact, grey not), the planned foothold ``plan.p_w_target``
(red), the swing reference ``plan.p_w_swing_ref`` (magenta) and the support polygon of the contacts in contact
(green lines). With *follow* the world is shifted so the base stays above the origin of the view. The side panel
shows a status text (``CoM height: 0.xxxx m``, the arms' torque and tracking error, and friends) and uPlot plots of chosen scalar fields over a sliding window; in replay,
play/pause, a time slider and a speed factor.

The page only reads: nothing is ever written to the blackboard.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from typing import Any

import numpy as np

from bruce.config import RobotConfig
from bruce.errors import UserError
from bruce.viz.fields import FieldRef, parse_field
from bruce.viz.geometry import RobotPoser, quat_wxyz, support_polygon

PHASES = {0: "double", 1: "stance_r", 2: "stance_l", 3: "flight"}
CONTACT_NAMES = ("toe_r", "heel_r", "toe_l", "heel_l")


def _rgb(rgba: tuple[float, ...]) -> tuple[int, int, int]:
    return tuple(int(round(255 * c)) for c in rgba[:3])  # type: ignore[return-value]


def status_text(snap: dict[str, Any], t: float | None) -> str:
    """The status panel's text (markdown) for a snapshot; ``t``: seconds shown (None: the state's own time)."""
    st = snap.get("state")
    if st is None:
        return "waiting for the `state` segment ..."
    pl = snap.get("plan")
    t_show = float(st["t_ns"]) / 1e9 if t is None else t
    com, dcm = st["p_wcom"], st["dcm"]
    contacts = " ".join(n for n, c in zip(CONTACT_NAMES, st["contact"]) if c) or "none"
    lines = [f"t: {t_show:.3f} s",
             f"CoM height: {com[2]:.4f} m",
             f"CoM xy: {com[0]:+.3f} {com[1]:+.3f} m",
             f"DCM xy: {dcm[0]:+.3f} {dcm[1]:+.3f} m",
             f"contacts: {contacts}",
             f"estimator valid: {int(st['valid'])}"]
    if pl is not None:
        lines += [f"phase: {PHASES.get(int(pl['phase']), int(pl['phase']))}, steps: {int(pl['step_count'])}",
                  f"target: {pl['p_w_target'][0]:+.3f} {pl['p_w_target'][1]:+.3f} m"]
    lines.append(arms_text(snap.get("arms")))
    return "\n\n".join(lines)


def arms_text(arms: Any) -> str:
    """The status line of the arms: held posture (no ``arms`` record) or the servos' torque and tracking error."""
    if arms is None:
        return "arms: held posture (no arms segment)"
    err = float(np.max(np.abs(np.asarray(arms["q"], float) - np.asarray(arms["q_goal"], float))))
    return f"arms: torque {'on' if int(arms['torque_on']) else 'OFF'}, max tracking error {err:.3f} rad"


class ViewApp:
    """The viser scene and GUI of one view, updated from snapshots (``{segment: record}``)."""

    def __init__(self, robot: RobotConfig, server: Any, plots: list[FieldRef], window_s: float = 10.0,
                 replay_duration: float | None = None):
        import trimesh

        self.server = server
        self.poser = RobotPoser(robot)
        self.half_width = robot.foot.width / 2
        sc, gui = server.scene, server.gui
        sc.configure_environment_map(None)       # no HDRI download: works offline
        sc.set_up_direction("+z")
        sc.add_light_ambient("/light/ambient", intensity=0.6)
        sc.add_light_directional("/light/sun", intensity=2.0, position=(1.0, -1.0, 3.0))
        server.initial_camera.position = (0.55, -0.75, 0.45)
        server.initial_camera.look_at = (0.0, 0.0, 0.22)
        self.world = sc.add_frame("/world", show_axes=False)
        sc.add_grid("/world/grid", width=20.0, height=20.0, cell_size=0.1, section_size=1.0)
        self.links = {ln.name: sc.add_frame(f"/world/robot/{ln.name}", show_axes=False) for ln in self.poser.links}
        for pr in self.poser.primitives:
            name = f"/world/robot/{pr.link}/{pr.name}"
            kw = dict(color=_rgb(pr.rgba), position=tuple(pr.p), wxyz=tuple(quat_wxyz(pr.R)))
            if pr.kind == "box":
                sc.add_box(name, dimensions=tuple(2 * np.asarray(pr.size)), **kw)
            else:
                cap = trimesh.creation.capsule(height=2 * pr.size[1], radius=pr.size[0], count=[10, 10])
                sc.add_mesh_simple(name, np.asarray(cap.vertices, np.float32), np.asarray(cap.faces, np.uint32),
                                   **kw)
        self.com = sc.add_icosphere("/world/com", radius=0.012, color=(255, 140, 0))
        self.com_ground = sc.add_icosphere("/world/com_ground", radius=0.006, color=(255, 140, 0))
        self.dcm = sc.add_icosphere("/world/dcm", radius=0.010, color=(30, 90, 255))
        self.target = sc.add_icosphere("/world/target", radius=0.010, color=(230, 20, 20))
        self.swing = sc.add_icosphere("/world/swing_ref", radius=0.007, color=(220, 0, 220))
        # the four contact points (toe, heel per leg): a green sphere shown in contact, a grey one otherwise
        self.feet = [(sc.add_icosphere(f"/world/contact/{n}_on", radius=0.006, color=(20, 200, 60)),
                      sc.add_icosphere(f"/world/contact/{n}_off", radius=0.006, color=(140, 140, 140)))
                     for n in CONTACT_NAMES]
        # support polygon: 8 segments (the hull of 4 contact segments has <= 8 corners; unused ones collapse onto a
        # corner) relative to a frame at the polygon's centroid. The frame moves by pose updates (applied by the
        # client at once); the points change only when the polygon's shape does (contact changes), because array
        # updates reach a slow browser later than pose updates and would trail the robot.
        self.support_frame = sc.add_frame("/world/support", show_axes=False)
        self.support = sc.add_line_segments("/world/support/polygon", np.zeros((8, 2, 3), np.float32),
                                            (20, 180, 60), thickness=3.0, thickness_units="screen")
        self._support_shape = np.zeros((0, 2))

        self.follow = gui.add_checkbox("follow robot", initial_value=True)
        self.status = gui.add_markdown(status_text({}, None))
        self.window_s = window_s
        self.plots: list[tuple[FieldRef, Any, deque, deque]] = []
        with gui.add_folder("plot a field"):
            self.new_field = gui.add_text("SEG.FIELD[i]", initial_value="state.v_wcom[0]")
            self.add_button = gui.add_button("add plot")
            self.field_error = gui.add_markdown("")
        self.add_button.on_click(lambda _: self._add_from_gui())
        for ref in plots:
            self.add_plot(ref)
        self.replay = None
        if replay_duration is not None:
            with gui.add_folder("replay"):
                self.replay = {
                    "play": gui.add_checkbox("play", initial_value=True),
                    "time": gui.add_slider("time [s]", min=0.0, max=max(replay_duration, 1e-3), step=0.002,
                                           initial_value=0.0),
                    "speed": gui.add_number("speed", initial_value=1.0, min=0.05, max=20.0, step=0.05),
                }
        self._last_plot = 0.0

    def add_plot(self, ref: FieldRef) -> None:
        """Add a live plot of one scalar field (appended to the side panel)."""
        handle = self.server.gui.add_uplot(data=(np.zeros(1), np.zeros(1)),
                                           series=(self._series("t [s]"), self._series(ref.label, "#d9480f")),
                                           title=ref.label, aspect=2.0, scales=self._x_scale())
        self.plots = self.plots + [(ref, handle, deque(), deque())]   # swapped whole: the update thread iterates

    def _add_from_gui(self) -> None:
        try:
            ref = parse_field(self.new_field.value)
        except UserError as e:
            self.field_error.content = f"*{e}*"
            return
        self.field_error.content = ""
        self.add_plot(ref)

    @staticmethod
    def _x_scale() -> Any:
        import viser.uplot as uplot

        return {"x": uplot.Scale(time=False, auto=True)}

    @staticmethod
    def _series(label: str, stroke: str | None = None) -> Any:
        import viser.uplot as uplot

        return uplot.Series(label=label, stroke=stroke, width=2) if stroke else uplot.Series(label=label)

    def update(self, snap: dict[str, Any], t: float | None = None) -> None:
        """Move everything to ``snap``; ``t`` is the time shown (replay) or None (the state's time)."""
        st = snap.get("state")
        if st is None:
            return
        pl = snap.get("plan")
        p_wb = np.asarray(st["p_wb"], float)
        arms = snap.get("arms")
        poses = self.poser.link_poses(p_wb, st["R_wb"], st["q_model"][7:17], None if arms is None else arms["q"])
        shift = np.array([-p_wb[0], -p_wb[1], 0.0]) if self.follow.value else np.zeros(3)
        contact = np.asarray(st["contact"], bool)
        feet = np.asarray(st["p_w_foot"], float)
        poly = support_polygon(feet, contact, self.half_width)
        with self.server.atomic():
            self.world.position = tuple(shift)
            for name, (p, R) in poses.items():
                h = self.links[name]
                h.position = tuple(p)
                h.wxyz = tuple(quat_wxyz(R))
            self.com.position = tuple(st["p_wcom"])
            self.com_ground.position = (float(st["p_wcom"][0]), float(st["p_wcom"][1]), 0.001)
            self.dcm.position = (float(st["dcm"][0]), float(st["dcm"][1]), 0.002)
            for i, (on, off) in enumerate(self.feet):
                p = tuple(feet[i // 2, i % 2])          # contacts toe_r, heel_r, toe_l, heel_l
                on.position, off.position = p, p
                on.visible, off.visible = bool(contact[i]), not contact[i]
            if pl is not None:
                self.target.position = tuple(pl["p_w_target"])
                self.swing.position = tuple(pl["p_w_swing_ref"])
            self._draw_support(poly)
            self.status.content = status_text(snap, t)
        self._update_plots(snap, float(st["t_ns"]) / 1e9)

    def _draw_support(self, poly: np.ndarray) -> None:
        if len(poly) < 2:
            self.support.visible = False
            return
        c = poly.mean(axis=0)
        rel = poly[:8] - c
        self.support_frame.position = (float(c[0]), float(c[1]), 0.002)
        same = rel.shape == self._support_shape.shape and np.max(np.abs(rel - self._support_shape)) < 1e-3
        if not same:
            P = np.c_[rel, np.zeros(len(rel))]
            segs = np.empty((8, 2, 3), np.float32)
            segs[:] = P[0]
            segs[: len(P), 0] = P
            segs[: len(P), 1] = np.roll(P, -1, axis=0)
            self.support.points = segs
            self._support_shape = rel
        self.support.visible = True

    def _update_plots(self, snap: dict[str, Any], t: float) -> None:
        now = time.monotonic()
        for ref, _, ts, ys in self.plots:
            v = ref.value(snap)
            if v is None:
                continue
            if ts and t < ts[-1]:   # time went back (restart, replay seek): start over
                ts.clear()
                ys.clear()
            if not ts or t > ts[-1]:
                ts.append(t)
                ys.append(v)
            while ts and ts[0] < t - self.window_s:
                ts.popleft()
                ys.popleft()
        if now - self._last_plot < 0.1:  # plots at 10 Hz: the browser redraws them whole
            return
        self._last_plot = now
        for _, handle, ts, ys in self.plots:
            if len(ts) >= 2:
                handle.data = (np.array(ts), np.array(ys))


def run_live(app: ViewApp, source: Any, rate_hz: float, stop: threading.Event) -> None:
    """Poll the live blackboard at ``rate_hz`` and update the view on every new ``state`` until ``stop``."""
    last = -1
    period = 1.0 / rate_hz
    while not stop.is_set():
        t0 = time.monotonic()
        snap = source.poll()
        seq = source.seqs.get("state", -1)
        if seq != last and "state" in snap:
            app.update(snap)
            last = seq
        stop.wait(max(0.0, period - (time.monotonic() - t0)))


def run_replay(app: ViewApp, source: Any, rate_hz: float, stop: threading.Event) -> None:
    """Play ``source`` (a :class:`bruce.viz.source.ReplaySource`) under the replay controls until ``stop``."""
    ctl = app.replay
    assert ctl is not None
    t = 0.0
    shown = None
    period = 1.0 / rate_hz
    tick = time.monotonic()
    while not stop.is_set():
        now = time.monotonic()
        dt, tick = now - tick, now
        ended = False
        if abs(float(ctl["time"].value) - t) > 1e-9 and shown is not None:
            t = float(ctl["time"].value)       # the user moved the slider
        elif ctl["play"].value:
            t += dt * float(ctl["speed"].value)
            if t > source.duration:
                t = source.duration
                ended = True
            ctl["time"].value = t
            t = float(ctl["time"].value)       # the slider's own rounding
        if t != shown:
            app.update(source.at(t), t)
            shown = t
        if ended:   # after the last frame is shown: "paused at the end" means the end is on screen
            ctl["play"].value = False
        stop.wait(period)
