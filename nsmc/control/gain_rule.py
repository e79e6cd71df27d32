"""Matched gains: every controller tuned to the same nominal closed-loop poles.

A fair head-to-head needs one yardstick for "well tuned". nsmc's is pole placement on the
nominal, decoupled joint loop: each law's gains are chosen so that, with its model (or its
Adaline, or its adapted parameters) exact, joint j's error has a pole at −α_j (the position
error, the sliding surface's slope) and one at −ω_j (the faster velocity loop). The rule
for each law is its ``Controller.matched_gains``; this module evaluates the joint inertias
H_jj at a configuration (the reference's start) and asks every law for its gains. It holds the
helpers of the gain rule (``nsmc.control.auto_gains``, which imports it; never the reverse):
the matched gains at given poles and the coupling measures of H.

At T = 1 ms the velocity loop of the model-free laws is stable for ω_j T up to about 0.7
(K_d T / H_jj is the discrete loop gain), which bounds ω, but only where the joints are
decoupled. The coupled loop H Ṡ_r = −K_d S_r with K_d = diag(ω_j H_jj) runs at rates up to
ρ = λ_max(H⁻¹ K_d), which can be far above every ω_j: ``velocity_loop_rate``, whose limit
``STABLE_RHO_T`` comes from the runs of docs/robots.md ("Other robots").
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from nsmc.control.controller import broadcast_gain
from nsmc.control.registry import controller_class, controller_names
from nsmc.robots.robot import Robot

#: ρT up to which every run measured was stable (``nsmc gains`` warns above it)
STABLE_RHO_T = 0.9


def matched_gains(
    robot: Robot,
    q: np.ndarray,
    alpha: float | list[float] | np.ndarray,
    omega: float | list[float] | np.ndarray,
    names: list[str] | None = None,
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


def joint_inertia(robot: Robot, q: np.ndarray) -> np.ndarray:
    """H(q), symmetric whichever triangles the binding fills (pin 4.1's Python crba fills both;
    the C++ one, and older bindings, the upper only)."""
    H = pin.crba(robot.model, robot.model.createData(), q)
    return np.triu(H) + np.triu(H, 1).T


def coupled_rate(H: np.ndarray, kd: np.ndarray) -> float:
    """λ_max(H⁻¹ K_d) [1/s] for a diagonal K_d (given as its diagonal)."""
    # H⁻¹ K_d is similar to the symmetric K_d^½ H⁻¹ K_d^½: real, positive eigenvalues
    root = np.sqrt(kd)
    return float(np.max(np.linalg.eigvalsh(root[:, None] * np.linalg.inv(H) * root[None, :])))


def coupling(H: np.ndarray) -> float:
    """λ_max(H⁻¹ diag H) ≥ 1: how much faster than ω the coupled velocity loop runs."""
    return coupled_rate(H, np.diag(H))


def velocity_loop_rate(robot: Robot, q: np.ndarray, omega: float | list[float] | np.ndarray) -> float:
    """ρ = λ_max(H⁻¹ diag(ω_j H_jj)) [1/s]: the fastest rate of the coupled velocity loop that
    the rule's K_d gives at q (ω itself when H is diagonal)."""
    H = joint_inertia(robot, q)
    return coupled_rate(H, broadcast_gain("gain rule", "omega", omega, robot.n) * np.diag(H))
