"""A real browser on the live view: ``qpkin run --view`` and ``qpkin view`` on a served session.

Headless Chromium from the system packages (``.ci/run`` installs it), driven by Playwright with
``executable_path``, WebGL 2 on the CPU (SwiftShader). For each page: it connects (the 3-D
view fills with the robot's light-grey links on the viewer's background), and the pixels of the
region where the arm is change between two screenshots taken one second apart while the robot
moves. One screenshot per view is kept under ``docs/img/`` when ``QPKIN_SAVE_SCREENSHOTS=1``.

The pages take a while to load on a shared CPU (the viewer is WebAssembly): each check polls
for up to :data:`LOAD_TIMEOUT_S`.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from view_processes import qpkin_process, read_url, stop

pytest.importorskip("rerun")
playwright_api = pytest.importorskip("playwright.sync_api")

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
if CHROMIUM is None:
    if os.environ.get("CI"):
        raise RuntimeError("CI must provide chromium (.ci/run installs it)")
    pytest.skip("no system chromium (apt-get install chromium)", allow_module_level=True)

ROOT = Path(__file__).resolve().parents[1]
IMG = ROOT / "docs" / "img"
LOAD_TIMEOUT_S = 120.0
FLAGS = ["--headless=new", "--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader"]
#: The 3-D view's region of a 1280×800 page (the left 3/5, between the top bar and the time panel).
REGION = (slice(60, 760), slice(0, 760))
#: A pixel "changed" when a channel moved by more than this (0..255).
PIXEL_DELTA = 30
#: Light-grey link pixels (the models' rgba 0.95 shaded): all channels above this, near-equal.
LINK_MIN = 120


def _pixels(png: bytes) -> np.ndarray:
    from io import BytesIO

    from PIL import Image

    return np.asarray(Image.open(BytesIO(png)).convert("RGB"), dtype=np.int16)


def link_pixels(img: np.ndarray) -> int:
    """Pixels of the 3-D region that look like a shaded grey link."""
    r = img[REGION]
    grey = (r.min(axis=2) > LINK_MIN) & (r.max(axis=2) - r.min(axis=2) < 25)
    return int(grey.sum())


def changed_fraction(a: np.ndarray, b: np.ndarray) -> float:
    """Fraction of the 3-D region's pixels that changed between two screenshots."""
    d = np.abs(a[REGION] - b[REGION]).max(axis=2)
    return float((d > PIXEL_DELTA).mean())


def watch_page(url: str, save_as: Path | None) -> tuple[int, float]:
    """Load ``url``; once the robot is drawn take two screenshots 1 s apart.

    Returns (link pixels of the first, changed fraction). Fails if the robot never appears.
    """
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=FLAGS)
        try:
            page = browser.new_page(viewport={"width": 1280, "height": 800})
            page.set_default_timeout(1000 * LOAD_TIMEOUT_S)
            page.goto(url)
            page.wait_for_timeout(5000)
            deadline = time.monotonic() + LOAD_TIMEOUT_S
            first = _pixels(page.screenshot())
            while link_pixels(first) < 5000 and time.monotonic() < deadline:
                page.wait_for_timeout(2000)
                first = _pixels(page.screenshot())
            page.wait_for_timeout(3000)  # let the viewer catch up with the live data
            shot = page.screenshot()
            first = _pixels(shot)
            page.wait_for_timeout(1000)
            second = _pixels(page.screenshot())
            if save_as is not None:
                save_as.parent.mkdir(parents=True, exist_ok=True)
                save_as.write_bytes(shot)
            return link_pixels(first), changed_fraction(first, second)
        finally:
            browser.close()


def _save(name: str) -> Path | None:
    return IMG / name if os.environ.get("QPKIN_SAVE_SCREENSHOTS") == "1" else None


def test_the_page_of_a_running_qpkin_run_view_draws_the_arm_moving(tmp_path: Path) -> None:
    proc = qpkin_process("run", "--view", "--view-port", "0", "--duration", "300", "--out", str(tmp_path),
                         "-q")
    try:
        url = read_url(proc)
        links, changed = watch_page(url, _save("view_run.png"))
    finally:
        stop(proc, signal.SIGTERM)  # ends the run and its view (Ctrl-C once would leave the view up)
    assert links >= 5000, f"the robot was not drawn ({links} link pixels)"
    assert changed >= 0.002, f"the arm did not move on the page ({changed:.4%} of the region changed)"


@pytest.fixture
def served_session() -> Iterator[tuple[str, str]]:
    """A local qpkin service with a session whose writer ticks a circle at 500 Hz (a thread)."""
    from qpkin.client import Client
    from qpkin.service.process import ServerProcess

    stop = threading.Event()
    with ServerProcess() as srv:
        writer = Client(srv.address, config_name="panda_circle", name="circle-driver")
        q = None

        def drive() -> None:
            nonlocal q
            import qpkin

            robot = qpkin.Robot.builtin("panda")
            q = robot.q_home.copy()
            T0 = robot.fk(q, "tcp")
            t0 = time.monotonic()
            k = 0
            while not stop.is_set():
                t = time.monotonic() - t0
                w = 2 * np.pi / 3.0
                T = T0.copy()
                T[:3, 3] += 0.1 * np.array([np.cos(w * t) - 1.0, np.sin(w * t), 0.0])
                V = np.zeros(6)
                V[:3] = 0.1 * w * np.array([-np.sin(w * t), np.cos(w * t), 0.0])
                cmd = writer.tick(q, targets={"tcp": {"pose": T, "twist": V, "twist_frame": "world"}})
                if cmd.q_next.size:
                    q = cmd.q_next
                k += 1
                time.sleep(max(0.0, t0 + k * 0.002 - time.monotonic()))

        th = threading.Thread(target=drive, daemon=True)
        th.start()
        try:
            yield srv.address, writer.session_id
        finally:
            stop.set()
            th.join(10)
            writer.close()


def test_the_page_of_qpkin_view_on_a_served_session_draws_the_arm_moving(
    served_session: tuple[str, str],
) -> None:
    address, session_id = served_session
    proc = qpkin_process("view", "--address", address, "--session", session_id, "--port", "0")
    try:
        url = read_url(proc)
        links, changed = watch_page(url, _save("view_session.png"))
    finally:
        stop(proc, signal.SIGTERM)  # ends the run and its view (Ctrl-C once would leave the view up)
    assert links >= 5000, f"the robot was not drawn ({links} link pixels)"
    assert changed >= 0.002, f"the arm did not move on the page ({changed:.4%} of the region changed)"


def test_qpkin_view_plays_a_recording_in_the_same_page(tmp_path: Path) -> None:
    rrd = tmp_path / "run.rrd"
    cmd = [sys.executable, "-m", "qpkin.cli", "run", "--duration", "3", "--out", str(tmp_path)]
    cmd += ["--record", str(rrd)]
    done = subprocess.run([*cmd, "-q"], capture_output=True, text=True, timeout=300, stdin=subprocess.DEVNULL)
    assert done.returncode == 0, done.stdout + done.stderr
    proc = qpkin_process("view", str(rrd), "--port", "0")
    try:
        url = read_url(proc)
        links, _ = watch_page(url, None)
    finally:
        stop(proc)
    assert links >= 5000, f"the recorded robot was not drawn ({links} link pixels)"
