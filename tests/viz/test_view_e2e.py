"""bruce view end to end: a lockstep stack walks, the page loads in headless Chromium, its 3D canvas shows the robot,
and the CoM height it displays changes as the robot walks. The screenshot is kept as a test artifact
(``<pytest tmp dir>/view.png``; set ``BRUCE_VIEW_SCREENSHOT=path`` to also copy it there, e.g. docs/view.png).

Skips (with the reason) when no Chromium is installed: ``.ci/run`` installs Debian's ``chromium``.
"""

from __future__ import annotations

import io
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

pytest.importorskip("viser", reason="viser not installed (pip install -e '.[viz]')")

from bruce.viz.browser import Browser, find_chromium  # noqa: E402

pytestmark = pytest.mark.skipif(find_chromium() is None,
                                reason="no chromium on PATH (apt-get install chromium; .ci/run does it)")

COM_JS = ("(document.body && document.body.innerText.includes('estimator valid: 1') && "
          "(document.body.innerText.match(/CoM height: ([-0-9.]+) m/) || [])[1]) || ''")
T_JS = "(document.body && (document.body.innerText.match(/t: ([-0-9.]+) s/) || [])[1]) || ''"
TORSO_RGB = np.array([217, 128, 51])  # config/robot.toml torso colour (0.85, 0.5, 0.2), lit


def _bruce(*args: str, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "bruce.cli.main", *args], **kw)


def _url(view: subprocess.Popen, timeout: float = 120.0) -> str:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        line = view.stdout.readline()
        if not line:
            break
        m = re.search(r"bruce view: (http://\S+/)", line)
        if m:
            return m.group(1)
    raise AssertionError(f"bruce view printed no URL (exit code {view.poll()})")


def _stop(p: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 60.0) -> None:
    if p.poll() is None:
        p.send_signal(sig)
        try:
            p.wait(timeout)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(10)


def test_view_shows_walking_robot(tmp_path):
    from PIL import Image

    ns = f"tview{os.getpid()}"
    view = _bruce("view", "--robot", ns, "--port", "0", "--duration", "600", stdout=subprocess.PIPE,
                  stderr=subprocess.STDOUT, text=True)
    stack = None
    try:
        url = _url(view)
        with Browser(width=1280, height=800, timeout=120) as b:
            b.goto(url)
            b.wait_for("document.body && document.body.innerText.includes('waiting for the')", timeout=120)
            assert b.evaluate("document.querySelectorAll('canvas').length") >= 1
            stack = _bruce("launch", "sim", "--runner", "lockstep", "--robot", ns, "--duration", "30",
                           "--vx", "0.3", "--json", stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
            coms: list[float] = []
            ts: list[float] = []
            deadline = time.monotonic() + 240
            while time.monotonic() < deadline and stack.poll() is None:
                com, t = b.evaluate(COM_JS), b.evaluate(T_JS)
                if com:
                    coms.append(float(com))
                    ts.append(float(t))
                if len(set(coms)) >= 4 and ts[-1] > 2.0:
                    break
                time.sleep(0.3)
            assert coms, f"the page never showed a CoM height (stack rc {stack.poll()})"
            assert ts[-1] > ts[0], "the displayed time did not advance"
            assert len(set(coms)) >= 2, f"displayed CoM height did not change: {coms}"
            assert all(0.2 < c < 0.6 for c in coms), coms   # a standing/walking BRUCE, not garbage
            b.evaluate("document.querySelectorAll('[class*=Notification] button').forEach(x => x.click())")
            time.sleep(1.0)
            png = b.screenshot()
    finally:
        if stack is not None:
            _stop(stack)
        _stop(view, signal.SIGTERM, 30)
    shot = tmp_path / "view.png"
    shot.write_bytes(png)
    if os.environ.get("BRUCE_VIEW_SCREENSHOT"):
        shutil.copy(shot, os.environ["BRUCE_VIEW_SCREENSHOT"])
    img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(int)
    scene = img[:, : int(img.shape[1] * 0.7)]          # left of the side panel
    # the canvas is not blank: the robot's torso colour is there, and the scene has real structure
    torso = np.sum(np.abs(scene - TORSO_RGB).sum(axis=2) < 90)
    assert torso > 300, f"torso-coloured pixels: {torso} (screenshot {shot})"
    assert len(np.unique(scene.reshape(-1, 3), axis=0)) > 200
    assert not any(n.startswith(f"bruce.{ns}.") for n in os.listdir("/dev/shm"))
