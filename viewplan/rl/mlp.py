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

    def trace(self) -> Trace:
        """A fresh (zero) eligibility trace over this network's parameters."""
        return Trace(self)

    def gradient(self, active: np.ndarray) -> np.ndarray:
        g = np.zeros_like(self.theta)
        self.add_gradient(active, g)
        return g


class Trace:
    """An eligibility trace e over the network's parameters, stored sparsely.

    e is zero outside the hidden-weight columns of inputs seen since the last reset (plus the
    biases and output weights), so it keeps only those columns: ``e <- e + ∇Φ``, ``e <- μ e`` and
    ``θ <- θ + s e`` then cost O(H x columns touched) instead of O(H x D).
    """

    def __init__(self, net: MLP):
        self.net = net
        self.reset()

    def reset(self) -> None:
        """e <- 0."""
        h = self.net.hidden
        self.columns: list[int] = []
        self._slot: dict[int, int] = {}
        self._w = np.zeros((h, 8))
        self._rest = np.zeros(2 * h + 1)  # hidden biases, output weights, output bias

    def _slots(self, active: np.ndarray) -> np.ndarray:
        for j in active.tolist():
            if j not in self._slot:
                self._slot[j] = len(self.columns)
                self.columns.append(j)
        if len(self.columns) > self._w.shape[1]:
            grown = np.zeros((self._w.shape[0], 2 * len(self.columns)))
            grown[:, : self._w.shape[1]] = self._w
            self._w = grown
        return np.fromiter((self._slot[j] for j in active.tolist()), dtype=np.int64, count=len(active))

    def add_gradient(self, active: np.ndarray) -> float:
        """e <- e + ∇_θ Φ(x) (eq. 5a-5b); returns Φ(x)."""
        net = self.net
        sigma = net.hidden_activations(active)
        g_hidden = net.w * sigma * (1.0 - sigma)
        slots = self._slots(active)  # may grow self._w, so before indexing it
        self._w[:, slots] += g_hidden[:, None]
        h = net.hidden
        self._rest[:h] += g_hidden
        self._rest[h: 2 * h] += sigma
        self._rest[-1] += 1.0
        return float(net.theta[-1] + net.w @ sigma)

    def decay(self, factor: float) -> None:
        """e <- μ e."""
        self._w[:, : len(self.columns)] *= factor
        self._rest *= factor

    def apply(self, step: float) -> None:
        """θ <- θ + step · e."""
        net, k = self.net, len(self.columns)
        if k:
            net.W[:, self.columns] += step * self._w[:, :k]
        net.theta[net.hidden * net.n_inputs:] += step * self._rest

    def dense(self) -> np.ndarray:
        """e in theta's layout (for tests)."""
        e = np.zeros_like(self.net.theta)
        h, d = self.net.hidden, self.net.n_inputs
        e[: h * d].reshape(h, d)[:, self.columns] = self._w[:, : len(self.columns)]
        e[h * d:] = self._rest
        return e
