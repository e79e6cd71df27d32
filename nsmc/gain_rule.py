"""Matched gains: every controller tuned to the same nominal closed-loop poles.

A fair head-to-head needs one yardstick for "well tuned". nsmc's is pole placement on the
nominal, decoupled joint loop: each law's gains are chosen so that, with its model (or its
Adaline, or its adapted parameters) exact, joint j's error has a pole at −α_j (the position
error, the sliding surface's slope) and one at −ω_j (the faster velocity loop). The rule
for each law is its ``Controller.matched_gains``; this module evaluates the joint inertias
H_jj at a configuration (the reference's start) and asks every law for its gains.

At T = 1 ms the velocity loop of the model-free laws is stable for ω_j T up to about 0.7
(K_d T / H_jj is the discrete loop gain), which bounds ω.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from nsmc.controller import broadcast_gain
from nsmc.registry import controller_class, controller_names
from nsmc.robot import Robot


def matched_gains(
    robot: Robot, q: np.ndarray, alpha: float | list[float], omega: float | list[float], names: list[str] | None = None
) -> dict[str, dict[str, list[float]]]:
    """Per controller name (default: every registered one), gains with poles −α and −ω.

    Args:
        robot: the nominal model whose H(q) diagonal sets the inertia per joint.
        q: configuration (nq) at which H is evaluated, e.g. q_d(0).
        alpha: position-error pole α [1/s], scalar or one per DOF.
        omega: velocity-loop pole ω [1/s], scalar or one per DOF.
    """
    inertia = np.diag(pin.crba(robot.model, robot.model.createData(), q)).copy()
    a = broadcast_gain("gain rule", "alpha", alpha, robot.n)
    w = broadcast_gain("gain rule", "omega", omega, robot.n)
    gains = {}
    for name in names or controller_names():
        rule = controller_class(name).matched_gains(a, w, inertia)
        gains[name] = {key: [float(x) for x in np.broadcast_to(value, robot.n)] for key, value in rule.items()}
    return gains
