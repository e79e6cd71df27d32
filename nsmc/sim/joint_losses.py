"""The joint losses a URDF's ``<dynamics>`` declares: viscous damping and dry friction.

``pin.aba`` and ``pin.rnea`` know neither, so the plant adds them to the torque, and a
model-based law that compensates them (computed torque) uses the same function.
"""

from __future__ import annotations

import numpy as np

#: Velocity scale of the tanh that smooths dry friction [rad/s] (the plant's default).
FRICTION_SMOOTHING = 0.02


def joint_losses(
    damping: np.ndarray,
    friction: np.ndarray | None,
    v: np.ndarray,
    smoothing: float = FRICTION_SMOOTHING,
    stribeck: np.ndarray | None = None,
    stribeck_velocity: float = 1.0,
) -> np.ndarray:
    """Torque the joints lose to the URDF's ``<dynamics>``: D q̇ + F tanh(q̇ / v_s) [N m], and
    with a Stribeck term S (a scenario's plant, ``Friction.stribeck``) D q̇ + (F + S e^{−(q̇/v_st)²}) tanh(q̇ / v_s):
    the dry friction is F + S at rest and falls to F above the Stribeck velocity v_st.

    ``pin.aba`` and ``pin.rnea`` know neither term; ``friction`` None skips the tanh.
    """
    losses = damping * v
    if friction is not None and stribeck is not None:
        losses = losses + (friction + stribeck * np.exp(-((v / stribeck_velocity) ** 2))) * np.tanh(v / smoothing)
    elif friction is not None:
        losses = losses + friction * np.tanh(v / smoothing)
    return losses
