"""Offscreen video of a finished run, rendered from the logged configurations (never inside a control process).

MuJoCo picks its OpenGL backend when it is imported, so the frames are rendered in a child process started with
``MUJOCO_GL=egl`` (then ``osmesa`` if EGL fails). MP4 encoding needs the ``video`` extra (``imageio-ffmpeg``).
Without either, a one-line :class:`UserError` says what is missing.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile

import numpy as np

from bruce.errors import UserError


def render_video(xml: str, log: dict[str, np.ndarray], path: str, fps: float = 25.0, width: int = 640,
                 height: int = 480) -> int:
    """Write an MP4 of the run to ``path`` from ``log["t"]``/``log["qpos"]`` of model ``xml``; returns frames."""
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        raise UserError("--video needs the video extra: pip install -e '.[video]' (imageio-ffmpeg)") from None
    with tempfile.TemporaryDirectory(prefix="bruce-video-") as tmp:
        np.savez(os.path.join(tmp, "log.npz"), t=log["t"], qpos=log["qpos"])
        with open(os.path.join(tmp, "model.xml"), "w") as fh:
            fh.write(xml)
        err = ""
        for backend in ("egl", "osmesa"):
            env = dict(os.environ, MUJOCO_GL=backend, PYOPENGL_PLATFORM=backend)
            r = subprocess.run([sys.executable, "-m", "bruce.sim.render", tmp, path, str(fps), str(width),
                                str(height)], capture_output=True, text=True, env=env)
            if r.returncode == 0:
                return int(r.stdout.strip() or 0)
            err = (r.stderr.strip().splitlines() or ["unknown error"])[-1]
    raise UserError(f"--video: offscreen rendering failed with EGL and OSMesa ({err})")


def _render_main(tmp: str, path: str, fps: float, width: int, height: int) -> int:
    import imageio_ffmpeg
    import mujoco

    d = np.load(os.path.join(tmp, "log.npz"))
    model = mujoco.MjModel.from_xml_path(os.path.join(tmp, "model.xml"))
    model.vis.quality.offsamples = 0
    data = mujoco.MjData(model)
    r = mujoco.Renderer(model, height, width)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "base")
    cam.distance, cam.elevation, cam.azimuth = 1.6, -15.0, 120.0
    t, qpos = d["t"], d["qpos"]
    idx = np.searchsorted(t, np.arange(t[0], t[-1], 1.0 / fps)).clip(0, len(t) - 1)
    writer = imageio_ffmpeg.write_frames(path, (width, height), fps=fps, quality=7, macro_block_size=8)
    writer.send(None)
    for k in idx:
        data.qpos[:] = qpos[k]
        mujoco.mj_forward(model, data)
        r.update_scene(data, cam)
        writer.send(np.ascontiguousarray(r.render()))
    writer.close()
    r.close()
    return len(idx)


if __name__ == "__main__":
    a = sys.argv[1:]
    print(_render_main(a[0], a[1], float(a[2]), int(a[3]), int(a[4])))
