"""Live sessions of the browser viewer: ``nsmc view`` (replay a results folder, looping) and
the per-step observer of ``nsmc run --view`` (nsmc.experiment.live_view runs the experiment
under it), each on its own meshcat server.

The server is a child process bound to 127.0.0.1 (:mod:`nsmc.viewer.server`); it is stopped
when the session ends, by Ctrl-C, SIGTERM or an exception too.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pinocchio as pin

from nsmc.errors import ViewerError, interrupt_answered
from nsmc.results.folder import load_results_folder
from nsmc.viewer.scene import Scene, Track, robot_of, tracks_for
from nsmc.viewer.server import MeshcatServer, sigterm_as_interrupt


def check_rate(rate: float) -> None:
    if not 0 < rate < float("inf"):
        raise ViewerError(f"--rate must be positive, got {rate}")


def view_folder(folder: Path, rate: float = 1.0, loops: int = 0, port: int = 7000, out=print) -> None:
    """``nsmc view``: replay a results folder in real time × rate, looping, until Ctrl-C."""
    check_rate(rate)
    if not 1 <= port <= 65535:
        raise ViewerError(f"--port must be from 1 to 65535, got {port}")
    if loops < 0:
        raise ViewerError(f"--loops must be 0 (until Ctrl-C) or more, got {loops}")
    runs = load_results_folder(Path(folder))
    cache: dict = {}
    tracks = tracks_for(runs, [robot_of(result, cache) for _, result in runs])
    try:
        with sigterm_as_interrupt(), MeshcatServer(port) as server:
            out(server.announce())
            scene = Scene(server.visualizer(), tracks).build()
            server.show_legend(Path(folder).resolve().name, scene.legend())
            for warning in scene.warnings:
                out(f"warning: {warning}")
            for label, colour, trail in scene.legend():
                out(f"  {label}: {'ghost ' + colour if colour else 'robot in its own colours'}, trail {trail}")
            how = "looping; Ctrl-C to stop" if loops == 0 else f"{loops} time{'s' if loops > 1 else ''}; Ctrl-C stops it sooner"
            out(f"replaying {len(tracks)} run(s) at {rate:g}x real time, {how}")
            replay_live(scene, rate, loops)
    except KeyboardInterrupt:
        interrupt_answered()  # Ctrl-C is how a live replay ends
    out("viewer stopped")


def replay_live(scene: Scene, rate: float = 1.0, loops: int = 0, clock: Callable[[], float] = time.monotonic) -> int:
    """Play the runs in real time (× ``rate``) at the scene's fps, looping; ``loops`` 0 = forever.

    Returns the number of loops played (Ctrl-C ends it by KeyboardInterrupt).
    """
    check_rate(rate)
    end = max(float(t.t[-1]) for t in scene.tracks)
    played = 0
    while loops == 0 or played < loops:
        start = clock()
        trails: dict[int, list[np.ndarray]] = {id(t): [] for t in scene.tracks}
        for track in scene.tracks:
            scene.draw_trail(track, np.zeros((0, 3)))
        while True:
            sim_t = (clock() - start) * rate
            for track in scene.tracks:
                k = min(int(np.searchsorted(track.t, min(sim_t, end))), len(track.t) - 1)
                scene.pose(track, k)
                trails[id(track)].append(track.p[k])
                scene.draw_trail(track, np.array(trails[id(track)]))
            if sim_t >= end:
                break
            next_frame = start + (np.floor(sim_t * scene.fps) + 1) / scene.fps / rate
            time.sleep(max(0.0, next_frame - clock()))
        played += 1
        time.sleep(min(1.0, 0.5 / rate))  # hold the last pose a moment before looping
    return played


class LiveObserver:
    """The per-step hook of ``nsmc run --view``: shows the run as it is simulated.

    Called by the simulator every step with (k, t, q); it redraws at most ``fps`` times a
    second and sleeps so that simulated time does not run ahead of wall time × ``rate``
    (the display never slows a run below real time × rate; without ``--view`` there is no
    observer at all).
    """

    def __init__(self, scene: Scene, track: Track, rate: float = 1.0) -> None:
        self.scene, self.track, self.rate = scene, track, rate
        self.trail: list[np.ndarray] = []
        self.next_t = 0.0
        self.start: float | None = None
        self.data = track.robot.model.createData()

    def __call__(self, k: int, t: float, q: np.ndarray) -> None:
        if t < self.next_t:
            return
        if self.start is None:
            self.start = time.monotonic() - t / self.rate
        self.next_t = t + 1.0 / self.scene.fps
        robot = self.track.robot
        self.scene.pose(self.track, 0, q)
        pin.framesForwardKinematics(robot.model, self.data, q)  # own data: the plant's is the simulator's
        self.trail.append(self.data.oMf[robot.ee_frame_id].translation.copy())
        self.scene.draw_trail(self.track, np.array(self.trail))
        ahead = self.start + t / self.rate - time.monotonic()
        if ahead > 0:
            time.sleep(ahead)
