"""Other simulators as the plant, for side-by-side timing and dynamics checks (optional extra).

``pip install -e ".[peers]"`` installs MuJoCo and the Robotics Toolbox for Python. Each
module imports its simulator at import time, so import them only through ``available``.
"""

from __future__ import annotations

import importlib.util

__all__ = ["available"]

#: peer name -> (module of nsmc.sim.peers, the package it needs)
PEERS = {"mujoco": ("nsmc.sim.peers.mujoco_plant", "mujoco"), "rtb": ("nsmc.sim.peers.rtb_plant", "roboticstoolbox")}


def available() -> list[str]:
    """Names of the peers whose package is installed."""
    return [name for name, (_, package) in PEERS.items() if importlib.util.find_spec(package) is not None]
