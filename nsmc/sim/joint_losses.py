"""The joint losses a URDF's ``<dynamics>`` declares: viscous damping and dry friction.

``pin.aba`` and ``pin.rnea`` know neither, so the plant adds them to the torque, and a
model-based law that compensates them (computed torque) uses the same function.
"""

from __future__ import annotations

import numpy as np

#: Velocity scale of the tanh that smooths dry friction [rad/s] (the plant's default).
FRICTION_SMOOTHING = 0.02


def joint_losses(
    damping: np.ndarray, friction: np.ndarray | None, v: np.ndarray, smoothing: float = FRICTION_SMOOTHING
) -> np.ndarray:
    """Torque the joints lose to the URDF's ``<dynamics>``: D q̇ + F tanh(q̇ / v_s) [N m].

    ``pin.aba`` and ``pin.rnea`` know neither term; ``friction`` None skips the tanh.
    """
    losses = damping * v
    if friction is not None:
        losses = losses + friction * np.tanh(v / smoothing)
    return losses
