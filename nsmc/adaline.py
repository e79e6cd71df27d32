"""The Adaline of the paper (Widrow-Hoff): n linear neurons, no hidden layer.

Output y = Xᵀ Ŵ (identity activation) with weights Ŵ of shape (p, n): one neuron per joint,
each fed the same p inputs. Online update (28): dŴ/dt = −Γ X S_rᵀ, integrated by forward
Euler over the control period. Its size comes from the robot's n and the chosen input set
alone; nothing in an experiment file states it.
"""

from __future__ import annotations

import numpy as np

from nsmc.errors import BadParameter


class Adaline:
    """n linear neurons sharing p inputs.

    Args:
        inputs: p, the length of the input vector X.
        outputs: n, one neuron per joint.
        gamma: learning rate Γ (a positive scalar, i.e. Γ = γ I_p).
    """

    def __init__(self, inputs: int, outputs: int, gamma: float) -> None:
        if inputs < 1 or outputs < 1:
            raise BadParameter(f"an Adaline needs at least one input and one output, got {inputs} and {outputs}")
        if not (np.isfinite(gamma) and gamma > 0):
            raise BadParameter(f"Adaline learning rate gamma must be positive, got {gamma}")
        self.gamma = float(gamma)
        self.weights = np.zeros((inputs, outputs))  # Ŵ(t0) = 0

    @property
    def shape(self) -> tuple[int, int]:
        """(p, n): inputs by neurons."""
        return self.weights.shape

    def output(self, x: np.ndarray) -> np.ndarray:
        """Xᵀ Ŵ, one value per neuron."""
        return x @ self.weights

    def update(self, x: np.ndarray, error: np.ndarray, dt: float) -> None:
        """Ŵ ← Ŵ − dt Γ X errorᵀ (eq. 28 with error = S_r, forward Euler)."""
        self.weights -= (dt * self.gamma) * np.outer(x, error)
