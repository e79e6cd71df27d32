"""Headless Chromium for the viewer tests: screenshots of a URL and the robot's pixels in them.

Debian's Chromium (``/usr/bin/chromium``, installed by ``.ci/run`` when missing) renders
meshcat with software WebGL. It runs with a fresh profile and without background network
traffic (otherwise it hangs on refused connections), and with every host name resolving
nowhere and a dead proxy, so a page that reaches for the network finds nothing.
"""

from __future__ import annotations

import colorsys
import contextlib
import http.server
import os
import shutil
import signal
import subprocess
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from PIL import Image

CHROMIUM = "/usr/bin/chromium"
SIZE = (800, 600)


class ChromiumTimeout(AssertionError):
    """Chromium ran past its real-time limit (its own ``--timeout`` backstop did not end it)."""


def screenshot(
    url: str, out: Path, budget_ms: int = 5000, size: tuple[int, int] = SIZE, timeout: float = 300, real_wait: float = 0.0
) -> np.ndarray:
    """Render ``url`` and save a PNG to ``out``; returns the RGB pixels (H, W, 3) as uint8.

    ``real_wait`` [s]: give a live page that much wall time first. Chromium's virtual time
    jumps over idle periods, so a budget alone passes before a websocket's data arrives;
    virtual time stands still while a fetch is pending, so the page is shown in a frame
    next to an image that a local server answers only after ``real_wait`` seconds.
    """
    if not os.access(CHROMIUM, os.X_OK):  # one clear line, not a bare FileNotFoundError
        raise AssertionError(f"{CHROMIUM} not found: install Debian's Chromium (apt-get update && apt-get install -y chromium)")
    if real_wait > 0:
        with _slow_frame(url, real_wait) as framed:
            return screenshot(framed, out, budget_ms, size, timeout)
    profile = tempfile.mkdtemp(prefix="nsmc-chromium-")
    out = Path(out)
    out.unlink(missing_ok=True)
    args = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-quic",
        "--no-first-run",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--hide-scrollbars",
        "--proxy-server=127.0.0.1:9",  # a dead proxy: whatever is not loopback or file:// goes nowhere
        f"--user-data-dir={profile}",
        f"--window-size={size[0]},{size[1]}",
        f"--virtual-time-budget={budget_ms}",
        # a backstop in real time: a live page whose websocket never lets the renderer idle can
        # hold virtual time back for good on a loaded machine; Chromium then shoots what it has
        f"--timeout={int(max(timeout - 30, timeout / 2) * 1000)}",
        f"--screenshot={out}",
        url,
    ]
    # A session of its own, so that a timeout ends Chromium's helper processes too.
    proc = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _, stderr = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        raise ChromiumTimeout(f"chromium took more than {timeout} s on {url}") from None
    finally:
        if proc.poll() is not None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)  # helpers left behind, if any
        shutil.rmtree(profile, ignore_errors=True)
    if not out.is_file():
        raise AssertionError(f"chromium wrote no screenshot (exit {proc.returncode}): {stderr[-2000:]}")
    return np.asarray(Image.open(out).convert("RGB"))


def hue_mask(pixels: np.ndarray, rgb: tuple[float, float, float], hue_tol: float = 12.0, min_sat: float = 0.3) -> np.ndarray:
    """Pixels whose hue is within ``hue_tol`` degrees of ``rgb``'s and that are saturated.

    Shading changes a surface's brightness, transparency its saturation, but neither its hue;
    the sky, the grid and the black reference line are unsaturated.
    """
    target = colorsys.rgb_to_hsv(*rgb)[0] * 360.0
    p = pixels.astype(float) / 255.0
    mx, mn = p.max(axis=2), p.min(axis=2)
    delta = mx - mn
    sat = np.where(mx > 0, delta / np.maximum(mx, 1e-9), 0.0)
    r, g, b = p[..., 0], p[..., 1], p[..., 2]
    d = np.maximum(delta, 1e-9)
    hue = np.select([mx == r, mx == g], [((g - b) / d) % 6.0, (b - r) / d + 2.0], (r - g) / d + 4.0) * 60.0
    diff = np.abs((hue - target + 180.0) % 360.0 - 180.0)
    return (diff <= hue_tol) & (sat >= min_sat) & (mx > 0.15)


def centroid(mask: np.ndarray) -> np.ndarray:
    ys, xs = np.nonzero(mask)
    return np.array([xs.mean(), ys.mean()])


@contextlib.contextmanager
def _slow_frame(url: str, seconds: float):
    """A page on 127.0.0.1 framing ``url`` whose one image arrives after ``seconds``."""
    page = (
        "<html><body style='margin:0;overflow:hidden'>"
        f"<iframe src='{url}' style='border:0;width:100vw;height:100vh'></iframe>"
        "<img src='/slow' style='position:absolute;width:1px;height:1px'></body></html>"
    ).encode()

    class Handler(http.server.BaseHTTPRequestHandler):
        def do_GET(self):
            if self.path == "/slow":
                time.sleep(seconds)
                body, kind = _PIXEL, "image/gif"
            else:
                body, kind = page, "text/html"
            self.send_response(200)
            self.send_header("Content-Type", kind)
            self.send_header("Content-Length", str(len(body)))
            self.end_headers()
            self.wfile.write(body)

        def log_message(self, *args):
            pass

    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}/"
    finally:
        server.shutdown()
        server.server_close()


#: A 1x1 transparent GIF.
_PIXEL = bytes.fromhex("47494638396101000100800000000000ffffff21f90401000000002c00000000010001000002024401003b")
