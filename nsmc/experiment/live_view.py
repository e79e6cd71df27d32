"""``nsmc run --view``: an experiment run while the browser viewer shows each run as it is simulated.

The viewer wing draws (scene, server, the per-step observer); this module, above it, runs the
experiment under it, so the viewer never imports the experiment it shows.
"""

from __future__ import annotations

from nsmc.experiment.experiment import Experiment, run_experiment
from nsmc.viewer.live import LiveObserver, check_rate
from nsmc.viewer.scene import GHOST_COLOURS, Scene, Track
from nsmc.viewer.server import MeshcatServer, sigterm_as_interrupt


def run_with_view(experiment: Experiment, progress=None, rate: float = 1.0, out=print) -> list:
    """``nsmc run --view``: run the experiment while the viewer shows each run as it is simulated.

    The server starts first and the run waits for a browser to connect, so nothing is missed.
    """
    check_rate(rate)
    ref = experiment.reference()
    q0, _ = experiment.initial_state(ref)
    labels = [c.label for c in experiment.controllers]
    several = len(labels) > 1
    tracks = {
        label: Track(
            label, experiment.robot, ref.t, ref.q, ref.p, ref.p, GHOST_COLOURS[i % len(GHOST_COLOURS)] if several else None
        )
        for i, label in enumerate(labels)
    }
    with sigterm_as_interrupt(), MeshcatServer() as server:
        out(server.announce())
        vis = server.visualizer()
        scene = Scene(vis, list(tracks.values())).build()
        server.show_legend(experiment.name, scene.legend())
        for track in tracks.values():
            scene.pose(track, 0, q0)
        out("open it in a browser: the run starts when one connects (Ctrl-C to stop)")
        server.wait_for_browser()
        return run_experiment(experiment, progress, ref, observe=lambda label: LiveObserver(scene, tracks[label], rate))
