"""The Adaline of the paper (Widrow-Hoff): n linear neurons, no hidden layer.

Output y = Xᵀ Ŵ (identity activation) with weights Ŵ of shape (p, n): one neuron per joint,
each fed the same p inputs. Online update (28): dŴ/dt = −Γ X S_rᵀ, integrated by forward
Euler over the control period. Γ = γ I_p as in the paper, or one rate γ_j per neuron
(dŵ_j/dt = −γ_j X S_r,j): the Lyapunov term Σ_j w̃_jᵀ w̃_j / (2γ_j) keeps the paper's proof,
and a light wrist needs a slower neuron than a heavy shoulder. Its size comes from the
robot's n and the chosen input set alone; nothing in an experiment file states it.
"""

from __future__ import annotations

import numpy as np

from nsmc.errors import BadParameter


class Adaline:
    """n linear neurons sharing p inputs.

    Args:
        inputs: p, the length of the input vector X.
        outputs: n, one neuron per joint.
        gamma: learning rate: a positive scalar (Γ = γ I_p) or one per neuron (n values); a
            (p, n) array, one rate per weight, is set on ``gamma`` after construction (the
            NSMC's friction weights: controllers/neuro_sliding_mode.py).
    """

    def __init__(self, inputs: int, outputs: int, gamma: float | np.ndarray) -> None:
        if inputs < 1 or outputs < 1:
            raise BadParameter(f"an Adaline needs at least one input and one output, got {inputs} and {outputs}")
        gamma = np.asarray(gamma, dtype=float)
        if gamma.ndim not in (0, 1) or (gamma.ndim == 1 and gamma.shape != (outputs,)):
            raise BadParameter(f"Adaline learning rate gamma needs 1 or {outputs} values, got {gamma.size}")
        if not np.all(np.isfinite(gamma) & (gamma > 0)):
            raise BadParameter(f"Adaline learning rate gamma must be positive, got {gamma}")
        self.gamma = gamma
        self.weights = np.zeros((inputs, outputs))  # Ŵ(t0) = 0

    @property
    def shape(self) -> tuple[int, int]:
        """(p, n): inputs by neurons."""
        return self.weights.shape

    def output(self, x: np.ndarray) -> np.ndarray:
        """Xᵀ Ŵ, one value per neuron."""
        return np.dot(x, self.weights)  # x @ W, at half of matmul's call overhead on small arrays

    def update(self, x: np.ndarray, error: np.ndarray, dt: float, leakage: float = 0.0) -> None:
        """Ŵ ← Ŵ − dt (Γ X errorᵀ + σ Ŵ): eq. 28 with error = S_r, forward Euler; σ = ``leakage``
        [1/s] is the σ-modification (0, the paper's law, skips it)."""
        if leakage:
            self.weights *= 1.0 - dt * leakage
        # x[:, None] * (...) is np.outer's own product without its Python-level wrapper; a (p, n)
        # gamma multiplies error row by row, the same product per weight
        self.weights -= dt * (x[:, None] * (self.gamma * error))
