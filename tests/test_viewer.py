"""The browser viewer, end to end: real ``nsmc`` processes, a real meshcat server, Debian's
headless Chromium (``/usr/bin/chromium``; ``.ci/run`` installs it) and pixels of the robot's
own colours in the screenshots — absent from a screenshot of the empty scene, since the sky
and the grid always render.

Set ``NSMC_VIEWER_FIGURES=docs/figures`` to keep the screenshots the README shows.
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from browser import ChromiumTimeout, centroid, hue_mask, screenshot

from nsmc.results.result import Result
from nsmc.viewer.scene import GHOST_COLOURS, TRAIL_COLOUR, hex_rgb, stage
from nsmc.viewer.server import MeshcatServer

REPO = Path(__file__).resolve().parents[1]
EXPERIMENTS = REPO / "experiments"
LINK1_ORANGE = (0.95, 0.45, 0.10)  # planar2's link 1 (urdf/planar2.urdf)
LINK2_BLUE = (0.15, 0.45, 0.90)
UR5_SLATE = (0.25088, 0.34752, 0.4096)  # the UR5 meshes' blue-grey joint caps
FEW = 300  # pixels: a link of the arm covers thousands at 960 x 720

COMPARE = """
name = "compare_short"
[robot]
name = "planar2"
[reference]
kind = "circle"
preset = "paper"
posture = [-0.5, 1.5]
[simulation]
duration = 1.5
dt = 0.001
[initial]
offset = 0.3
[[controllers]]
name = "neuro_sliding_mode"
label = "NSMC"
kd = [30.0, 1.8]
alpha = 5.0
ki = 0.01
gamma = 10.0
[[controllers]]
name = "computed_torque"
label = "computed torque"
# slow on purpose (poles at -1): it stays 0.17 to 0.3 rad behind the NSMC after the first
# tenths of a second, so the two ghosts do not hide each other in a screenshot at any time
kp = 1.0
kv = 2.0
[metrics]
t_start = 0.5
"""


def nsmc_cmd(*args) -> list[str]:
    return [sys.executable, "-m", "nsmc.cli", *map(str, args)]


def nsmc(*args, timeout: float = 120) -> subprocess.CompletedProcess:
    proc = subprocess.run(nsmc_cmd(*args), cwd=REPO, capture_output=True, text=True, timeout=timeout)
    return proc


def shortened(source: Path, target: Path, duration: float = 1.5) -> Path:
    text = source.read_text()
    text = re.sub(r"(?m)^duration = .*$", f"duration = {duration}", text)
    text = re.sub(r"(?m)^t_start = .*$", "t_start = 0.5", text)
    target.write_text(text)
    return target


def keep(png: Path, name: str) -> None:
    """Copy a screenshot to $NSMC_VIEWER_FIGURES (the README's figures) when asked to."""
    folder = os.environ.get("NSMC_VIEWER_FIGURES")
    if folder:
        Path(folder).mkdir(parents=True, exist_ok=True)
        shutil.copy(png, Path(folder) / name)


def moved(a: np.ndarray, b: np.ndarray) -> float:
    """Share of the robot's pixels in one screenshot or the other but not both."""
    return float((a ^ b).sum() / max((a | b).sum(), 1))


def gone(pid: int, timeout: float = 10.0) -> bool:
    """The process has ended (no such process, or a zombie waiting for its reaper)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except (FileNotFoundError, ProcessLookupError):
            return True
        if state in ("Z", "X"):
            return True
        time.sleep(0.1)
    return False


def listeners(port: int) -> list[str]:
    """Local addresses (hex, as /proc/net shows them) listening on a TCP port."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            address, hex_port = fields[1].rsplit(":", 1)
            if int(hex_port, 16) == port and fields[3] == "0A":
                found.append(address)
    return found


class Session:
    """A running ``nsmc`` command whose stdout is read line by line, with timeouts."""

    def __init__(self, *args) -> None:
        self.proc = subprocess.Popen(nsmc_cmd(*args), cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: queue.Queue = queue.Queue()
        self.out: list[str] = []
        threading.Thread(target=self._pump, daemon=True).start()

    def _pump(self) -> None:
        for line in self.proc.stdout:
            self.lines.put(line.rstrip("\n"))
        self.lines.put(None)

    def wait_for(self, pattern: str, timeout: float = 60.0) -> re.Match:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            try:
                line = self.lines.get(timeout=max(0.01, deadline - time.monotonic()))
            except queue.Empty:
                break
            if line is None:
                break
            self.out.append(line)
            found = re.search(pattern, line)
            if found:
                return found
        raise AssertionError(f"no line matching {pattern!r}; output so far: {self.out}; stderr: {self._stderr()}")

    def _stderr(self) -> str:
        return self.proc.stderr.read() if self.proc.poll() is not None else "(running)"

    def rest(self, timeout: float = 30.0) -> str:
        self.proc.wait(timeout=timeout)
        while True:
            line = self.lines.get(timeout=5)
            if line is None:
                return "\n".join(self.out)
            self.out.append(line)

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


# --- fixtures: short runs written by the real command ------------------------------------------


@pytest.fixture(scope="module")
def work(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("viewer")


@pytest.fixture(scope="module")
def short_run(work) -> Path:
    """planar2 on the paper's circle for 1.5 s: a run folder with replay.html."""
    toml = shortened(EXPERIMENTS / "paper_theorem1.toml", work / "short.toml")
    proc = nsmc("run", toml, "--out", work / "short", "--no-plots", "--quiet")
    assert proc.returncode == 0, proc.stderr
    return work / "short"


@pytest.fixture(scope="module")
def compare_run(work) -> Path:
    (work / "compare.toml").write_text(COMPARE)
    proc = nsmc("compare", work / "compare.toml", "--out", work / "compare", "--no-plots", "--quiet")
    assert proc.returncode == 0, proc.stderr
    return work / "compare"


@pytest.fixture(scope="module")
def empty_scene(work):
    """A live meshcat server showing only the viewer's sky and grid, and its screenshot."""
    with MeshcatServer() as server:
        stage(server.visualizer())
        pixels = screenshot(server.web_url, work / "empty.png")
        yield server, pixels


def test_python_files_in_the_working_folder_do_not_run_in_the_server(tmp_path, monkeypatch):
    """The server's child process starts with ``-m``, which would put the working folder first
    on its import path: a ``zmq.py`` or ``json.py`` there (a downloaded robot folder's script) ran."""
    marker = tmp_path / "ran"
    for module in ("zmq", "json", "meshcat"):
        (tmp_path / f"{module}.py").write_text(f"open({str(marker)!r}, 'w').write({module!r})\nraise SystemExit(3)\n")
    monkeypatch.chdir(tmp_path)
    with MeshcatServer() as server:
        assert server.web_url.startswith("http://127.0.0.1:")
    assert not marker.exists()


def test_the_empty_scene_has_none_of_the_robots_colours(empty_scene):
    _, pixels = empty_scene
    for colour in (LINK1_ORANGE, LINK2_BLUE, UR5_SLATE, *map(hex_rgb, GHOST_COLOURS[:2])):
        assert hue_mask(pixels, colour).sum() == 0, colour
    assert pixels.std() > 1.0  # the sky's gradient and the grid did render


# --- live ----------------------------------------------------------------------------------------


def test_live_viewer_shows_the_robot_and_stops_its_server_on_ctrl_c(short_run, empty_scene, work):
    busy = empty_scene[0].web_port  # the empty scene's server holds this port
    session = Session("view", short_run, "--port", busy)
    try:
        note = session.wait_for(r"port (\d+) is busy; the viewer took port (\d+)")
        assert int(note.group(1)) == busy and int(note.group(2)) != busy
        found = session.wait_for(r"viewer: (http://127\.0\.0\.1:(\d+)/static/)\s+\(meshcat server pid (\d+)")
        url, port, pid = found.group(1), int(found.group(2)), int(found.group(3))
        session.wait_for(r"replaying 1 run\(s\)")
        assert listeners(port) == ["0100007F"]  # 127.0.0.1 only, no IPv6, no 0.0.0.0

        pixels = screenshot(url, work / "live.png", real_wait=1.5)
        orange = hue_mask(pixels, LINK1_ORANGE)
        assert orange.sum() > FEW, "planar2's orange link is not in the live view"
        x, y = centroid(orange)
        assert 0.15 * pixels.shape[1] < x < 0.85 * pixels.shape[1] and 0.1 * pixels.shape[0] < y < 0.9 * pixels.shape[0]
        assert hue_mask(pixels, LINK2_BLUE).sum() > FEW
        keep(work / "live.png", "viewer_live.png")

        session.proc.send_signal(signal.SIGINT)  # Ctrl-C
        out = session.rest()
    finally:
        session.kill()
    assert session.proc.returncode == 0, session.proc.stderr.read()
    assert "viewer stopped" in out
    assert gone(pid), f"meshcat server {pid} still running"
    assert listeners(port) == []


def test_a_killed_viewer_does_not_leave_its_server_running(short_run):
    session = Session("view", short_run)
    try:
        pid = int(session.wait_for(r"meshcat server pid (\d+)").group(1))
        session.wait_for(r"replaying")
        session.proc.send_signal(signal.SIGKILL)  # no chance to clean up: the server notices
        session.proc.wait(timeout=10)
    finally:
        session.kill()
    assert gone(pid), f"meshcat server {pid} outlived its killed parent"


def test_live_view_of_a_compare_folder_shows_one_ghost_per_controller(compare_run, work):
    session = Session("view", compare_run, "--rate", "0.5")
    try:
        found = session.wait_for(r"viewer: (\S+)\s+\(meshcat server pid (\d+)")
        url, pid = found.group(1), int(found.group(2))
        session.wait_for(r"NSMC: ghost #1f77b4")
        session.wait_for(r"computed torque: ghost #ff7f0e")
        session.wait_for(r"replaying 2 run\(s\) at 0.5x")
        with urllib.request.urlopen(url + "nsmc-legend.html", timeout=10) as answer:
            fragment = answer.read().decode()
        pixels = screenshot(url, work / "live_compare.png", real_wait=1.5)
        session.proc.send_signal(signal.SIGTERM)
        session.rest()
    finally:
        session.kill()
    assert "NSMC" in fragment and "computed torque" in fragment and "desired path" in fragment
    legend_box = pixels[:80, :260]  # the legend sits top left, a 12 px swatch per run
    for colour in GHOST_COLOURS[:2]:
        assert hue_mask(pixels, hex_rgb(colour)).sum() > FEW, f"no {colour} ghost in the live view"
        assert hue_mask(legend_box, hex_rgb(colour)).sum() >= 100, f"no {colour} swatch in the live page's legend"
    assert session.proc.returncode == 0
    assert gone(pid)


def test_run_view_shows_the_run_as_it_is_simulated_without_changing_it(short_run, work):
    start = time.monotonic()
    session = Session("run", work / "short.toml", "--view", "--out", work / "viewed", "--no-plots", "--no-html")
    try:
        found = session.wait_for(r"viewer: (\S+)\s+\(meshcat server pid (\d+)")
        url, pid = found.group(1), int(found.group(2))
        session.wait_for(r"the run starts when one connects")
        # Connecting starts the run; 2.5 s later its 1.5 s are over and the trail is drawn.
        pixels = screenshot(url, work / "run_view.png", real_wait=2.5)
        out = session.rest(timeout=60)
    finally:
        session.kill()
    assert session.proc.returncode == 0, session.proc.stderr.read()
    assert "results in" in out
    assert hue_mask(pixels, LINK1_ORANGE).sum() > FEW
    assert hue_mask(pixels, hex_rgb(TRAIL_COLOUR)).sum() > 20  # the trail the observer drew
    assert time.monotonic() - start > 1.5  # throttled to real time: 1.5 s of simulated time
    assert gone(pid)
    viewed = Result.load(work / "viewed" / "NSMC__Theorem_1_")
    plain = Result.load(short_run / "NSMC__Theorem_1_")
    assert np.array_equal(viewed.q, plain.q) and np.array_equal(viewed.tau, plain.tau)
    assert not (work / "viewed" / "replay.html").exists()  # --no-html


# --- recorded: replay.html ------------------------------------------------------------------------


def self_contained(html: Path) -> None:
    text = html.read_text()
    urls = set(re.findall(r"""(?:https?|wss?|ftp)://[^\s"'<>)]*""", text))
    # An XML namespace name (never fetched), and the template of meshcat's Viewer.connect(),
    # which only the live server's page calls.
    assert urls <= {"http://www.w3.org/1999/xhtml", "ws://${location.host}`"}, urls
    assert ".connect(" not in text.split("var viewer = new MeshCat.Viewer", 1)[1]
    assert not re.search(r"""(?:src|href)\s*=\s*["'](?!#|data:)""", text)  # no external script, style, image
    assert not re.search(r"""url\(\s*["']?(?!data:|#)[a-z]+:""", text)
    assert "<script src" not in text and "websocket" not in text.lower()[:2000]


@pytest.fixture(scope="module")
def paper_run(work) -> Path:
    proc = nsmc("run", EXPERIMENTS / "paper_theorem1.toml", "--out", work / "paper", "--no-plots", "--quiet")
    assert proc.returncode == 0, proc.stderr
    return work / "paper"


def test_replay_html_of_the_paper_run_plays_offline_and_the_arm_moves(paper_run, work):
    html = paper_run / "replay.html"
    size = html.stat().st_size
    print(f"replay.html of paper_theorem1: {size} bytes")
    assert size < 2_000_000
    self_contained(html)
    shots = {}
    for t in (0.5, 1.75):  # 0.7 revolution apart
        png = work / f"paper_t{t}.png"
        shots[t] = hue_mask(screenshot(f"{html.as_uri()}#t={t}", png), LINK1_ORANGE)
        assert shots[t].sum() > FEW, f"planar2 not visible at t = {t} s"
    assert moved(shots[0.5], shots[1.75]) > 0.3
    assert np.linalg.norm(centroid(shots[0.5]) - centroid(shots[1.75])) > 10
    keep(work / "paper_t1.75.png", "viewer_replay_paper.png")


def test_replay_html_plays_by_itself(short_run, work):
    """Without #t= the animation starts on load (checked after 2 s and 2.7 s of page time)."""
    html = (short_run / "replay.html").as_uri()
    early = hue_mask(screenshot(html, work / "auto_early.png", budget_ms=2000), LINK1_ORANGE)
    late = hue_mask(screenshot(html, work / "auto_late.png", budget_ms=2700), LINK1_ORANGE)
    assert early.sum() > FEW and late.sum() > FEW
    assert moved(early, late) > 0.05


@pytest.fixture(scope="module")
def ur5_run(work) -> Path:
    """The UR5 (example-robot-data, Collada meshes) on its circle for 1.5 s."""
    toml = shortened(EXPERIMENTS / "ur5_circle.toml", work / "ur5.toml")
    proc = nsmc("run", toml, "--out", work / "ur5", "--no-plots", "--quiet")
    assert proc.returncode == 0, proc.stderr
    return work / "ur5"


def test_live_view_of_a_mesh_robot(ur5_run, work):
    session = Session("view", ur5_run)
    try:
        found = session.wait_for(r"viewer: (\S+)\s+\(meshcat server pid (\d+)")
        url, pid = found.group(1), int(found.group(2))
        session.wait_for(r"replaying 1 run")
        # the meshes reach the page over the websocket, minutes later on a loaded machine: look
        # again, each wait twice the last, until they are drawn (or the last wait has passed).
        # A Chromium that hangs on the live page past its wait and a minute (it ran 300 s twice in
        # CI, its own --timeout backstop not firing) is killed and the next wait tried in a new one.
        pixels = np.zeros((1, 1, 3), dtype=np.uint8)
        for wait in (3.0, 6.0, 12.0, 24.0, 48.0, 96.0):
            try:
                pixels = screenshot(url, work / "live_ur5.png", real_wait=wait, timeout=wait + 60.0)
            except ChromiumTimeout:
                continue
            if hue_mask(pixels, UR5_SLATE, hue_tol=15, min_sat=0.2).sum() > FEW:
                break
        session.proc.send_signal(signal.SIGINT)
        session.rest()
    finally:
        session.kill()
    assert hue_mask(pixels, UR5_SLATE, hue_tol=15, min_sat=0.2).sum() > FEW, "the UR5's meshes are not in the live view"
    assert session.proc.returncode == 0
    assert gone(pid)


def test_replay_html_of_a_mesh_robot(ur5_run, work):
    html = ur5_run / "replay.html"
    print(f"replay.html of a 1.5 s ur5 run: {html.stat().st_size} bytes")
    self_contained(html)
    shots = {}
    for t in (0.1, 1.3):
        png = work / f"ur5_t{t}.png"
        shots[t] = hue_mask(screenshot(f"{html.as_uri()}#t={t}", png), UR5_SLATE, hue_tol=15, min_sat=0.2)
        assert shots[t].sum() > FEW, f"the UR5's meshes are not visible at t = {t} s"
    assert moved(shots[0.1], shots[1.3]) > 0.05
    keep(work / "ur5_t1.3.png", "viewer_replay_ur5.png")


def test_replay_html_of_a_compare_folder_shows_two_ghosts(compare_run, work):
    html = compare_run / "replay.html"
    self_contained(html)
    text = html.read_text()
    assert "NSMC" in text and "computed torque" in text  # the legend
    masks = {}
    for t in (0.15, 1.2):
        pixels = screenshot(f"{html.as_uri()}#t={t}", work / f"compare_t{t}.png")
        for colour in GHOST_COLOURS[:2]:
            masks[t, colour] = hue_mask(pixels, hex_rgb(colour))
            assert masks[t, colour].sum() > FEW, f"no {colour} ghost at t = {t} s"
    for colour in GHOST_COLOURS[:2]:
        assert moved(masks[0.15, colour], masks[1.2, colour]) > 0.2
    keep(work / "compare_t0.15.png", "viewer_replay_compare.png")


# --- bad input and missing meshes ----------------------------------------------------------------


def test_view_refuses_what_is_not_a_results_folder(work):
    for folder, fragment in ((work / "nowhere", "no such results folder"), (EXPERIMENTS, "not a results folder")):
        proc = nsmc("view", folder)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.strip().splitlines() == [proc.stderr.strip()] and proc.stderr.startswith("nsmc: error: ")
        assert fragment in proc.stderr and "Traceback" not in proc.stderr
    proc = nsmc("view", work / "nowhere", "--rate", "0")
    assert proc.returncode == 2 and "--rate must be positive" in proc.stderr


def test_a_missing_mesh_is_drawn_as_simple_geometry_with_a_warning(work):
    urdf = (REPO / "urdf" / "planar2.urdf").read_text()
    urdf = urdf.replace(
        '<geometry><box size="0.35 0.04 0.04"/></geometry>', '<geometry><mesh filename="meshes/gone.stl"/></geometry>'
    )
    (work / "planar2_nomesh.urdf").write_text(urdf)
    toml = shortened(EXPERIMENTS / "paper_theorem1.toml", work / "nomesh.toml", duration=0.5)
    toml.write_text(toml.read_text().replace('name = "planar2"', 'name = "planar2_nomesh.urdf"'))
    proc = nsmc("run", toml, "--out", work / "nomesh", "--no-plots", "--quiet")
    assert proc.returncode == 0, proc.stderr
    assert "viewer warning: mesh meshes/gone.stl of link 'link2' not found: drawn as simple geometry" in proc.stdout
    pixels = screenshot((work / "nomesh" / "replay.html").as_uri() + "#t=0.2", work / "nomesh.png")
    assert hue_mask(pixels, LINK1_ORANGE).sum() > FEW
    assert hue_mask(pixels, LINK2_BLUE).sum() > 50  # link 2's sphere, in link 2's colour
