"""One-hidden-layer sigmoid network with an affine output (eq. 4) and analytic gradients (eq. 5).

Inputs are sparse binary vectors given as the indices of their ones (the chosen views plus,
for Q agents, the one-hot λ), so the hidden pre-activation is a sum of a few weight columns.
All parameters live in one flat vector ``theta`` so eligibility traces are one array too.
"""

from __future__ import annotations

import numpy as np


class MLP:
    """Φ(x) = b + Σ_i w_i σ(Σ_j w_ij x_j + b_i).

    Parameters
    ----------
    n_inputs : int
        D, the length of the binary input vector.
    hidden : int
        Number of sigmoid units H (paper: 200).
    seed : int
    """

    def __init__(self, n_inputs: int, hidden: int = 200, seed: int = 0):
        self.n_inputs, self.hidden = n_inputs, hidden
        rng = np.random.default_rng(seed)
        self.theta = np.zeros(hidden * n_inputs + 2 * hidden + 1)
        self.W[:] = rng.normal(0.0, 1.0 / np.sqrt(8.0), (hidden, n_inputs))
        self.w[:] = rng.normal(0.0, 1.0 / np.sqrt(hidden), hidden)

    # views into theta: hidden weights w_ij (H, D), hidden biases b_i (H,), output weights w_i (H,), bias b
    @property
    def W(self) -> np.ndarray:
        return self.theta[: self.hidden * self.n_inputs].reshape(self.hidden, self.n_inputs)

    @property
    def b_hidden(self) -> np.ndarray:
        k = self.hidden * self.n_inputs
        return self.theta[k: k + self.hidden]

    @property
    def w(self) -> np.ndarray:
        k = self.hidden * self.n_inputs + self.hidden
        return self.theta[k: k + self.hidden]

    def hidden_activations(self, active: np.ndarray) -> np.ndarray:
        """(H,) σ_i for the input whose ones sit at ``active``."""
        z = self.W[:, active].sum(axis=1) + self.b_hidden
        return 1.0 / (1.0 + np.exp(-z))

    def value(self, active: np.ndarray) -> float:
        """Φ, eq. 4."""
        return float(self.theta[-1] + self.w @ self.hidden_activations(active))

    def values(self, actives: list[np.ndarray]) -> np.ndarray:
        """Φ for several inputs at once."""
        return np.array([self.value(a) for a in actives])

    def add_gradient(self, active: np.ndarray, out: np.ndarray, scale: float = 1.0) -> float:
        """out += scale * ∇_θ Φ (eq. 5a-5b); returns Φ. ``out`` has theta's layout."""
        sigma = self.hidden_activations(active)
        g_hidden = self.w * sigma * (1.0 - sigma)  # ∂Φ/∂b_i = w_i σ_i (1 - σ_i)
        h, d = self.hidden, self.n_inputs
        out_w = out[: h * d].reshape(h, d)
        out_w[:, active] += scale * g_hidden[:, None]  # ∂Φ/∂w_ij = w_i σ_i (1 - σ_i) x_j, zero where x_j = 0
        out[h * d: h * d + h] += scale * g_hidden
        out[h * d + h: h * d + 2 * h] += scale * sigma  # ∂Φ/∂w_i = σ_i
        out[-1] += scale  # ∂Φ/∂b = 1
        return float(self.theta[-1] + self.w @ sigma)

    def gradient(self, active: np.ndarray) -> np.ndarray:
        g = np.zeros_like(self.theta)
        self.add_gradient(active, g)
        return g
