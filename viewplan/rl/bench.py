"""``viewplan bench rl``: ms per training episode, sparse network vs a naive dense reference.

Each agent first trains on a memo of its own (cold: nothing shared with the agent before); the
reference runs the same agents on that warmed memo in this process and only swaps the network
for one that builds the dense input vector, the dense gradient and a dense trace vector, as a
direct transcription of eq. 4-5 and the algorithm boxes would.
"""

from __future__ import annotations

import time

import numpy as np

from ..coverage import Instance
from .agent import Config
from .env import Transitions
from .mlp import MLP
from .planning import make_agent


class DenseTrace:
    """e as a full parameter vector, updated with dense vector operations."""

    def __init__(self, net: DenseMLP):
        self.net, self.e = net, np.zeros_like(net.theta)

    def reset(self):
        self.e[:] = 0.0

    def add_gradient(self, active):
        return self.net.add_gradient(active, self.e)

    def decay(self, factor):
        self.e *= factor

    def apply(self, step):
        self.net.theta += step * self.e


class DenseMLP(MLP):
    """Same network, computed densely: W @ x over all D inputs and outer(g, x) gradients."""

    def trace(self):
        return DenseTrace(self)

    def _dense(self, active):
        x = np.zeros(self.n_inputs)
        x[active] = 1.0
        return x

    def hidden_activations(self, active):
        return 1.0 / (1.0 + np.exp(-(self.W @ self._dense(active) + self.b_hidden)))

    def add_gradient(self, active, out, scale=1.0):
        x = self._dense(active)
        sigma = self.hidden_activations(active)
        g = self.w * sigma * (1.0 - sigma)
        h, d = self.hidden, self.n_inputs
        out[: h * d] += scale * np.outer(g, x).ravel()
        out[h * d: h * d + h] += scale * g
        out[h * d + h: h * d + 2 * h] += scale * sigma
        out[-1] += scale
        return float(self.theta[-1] + self.w @ sigma)


def _timed(agent, episodes: int) -> np.ndarray:
    """(episodes,) milliseconds of each training episode."""
    stamps = [time.perf_counter()]
    agent.train(episodes, lambda _: stamps.append(time.perf_counter()))
    return 1000 * np.diff(stamps)


def run(instance: Instance, episodes: int, rcc: float = 1.0) -> int:
    """Per agent: cold episodes (empty NBV cache: the first 10), steady episodes (200 to the end,
    as training runs), and the dense reference network on the same warmed environment."""
    print(f"{instance.mesh.name}: {instance.mesh.n_faces} faces, {instance.n_views} candidates, {episodes} episodes "
          f"per agent, RCC {rcc}")
    t = time.perf_counter()
    instance.edge_candidates  # noqa: B018 -- once per instance
    print(f"setup (edge incidence and masks, once per instance): {time.perf_counter() - t:.2f} s")
    steady_from = min(200, episodes // 2)
    for method in ("sarsa", "watkins-q", "td"):
        memo = Transitions(instance, Config().lambdas)  # its own: nothing warmed by the agent before
        agent = make_agent(instance, method, rcc, Config(episodes=episodes), memo=memo)
        ms = _timed(agent, episodes)
        hit_rate = agent.env.hit_rate
        # the reference trains on the warmed memo so that only the network differs
        ref = make_agent(instance, method, rcc, Config(episodes=episodes), memo=memo)
        ref.net = DenseMLP(agent.net.n_inputs, agent.net.hidden, 0)
        dense = _timed(ref, episodes)
        warm = _timed(make_agent(instance, method, rcc, Config(episodes=episodes), memo=memo), episodes)
        print(f"{method:10s} cold {ms[:10].mean():8.2f} ms/ep (first 10), steady {ms[steady_from:].mean():7.3f} ms/ep "
              f"(episodes {steady_from}-{episodes}); warm cache {warm.mean():7.3f} ms/ep, dense reference "
              f"{dense.mean():7.3f} ms/ep: {dense.mean() / warm.mean():5.1f}x; NBV cache hit rate "
              f"{hit_rate:.3f} (training); best {len(agent.best_views)} views")
    # what a report does: the three agents in turn on the instance's one shared memo
    memo, total = Transitions(instance, Config().lambdas), 0.0
    for method in ("sarsa", "watkins-q", "td"):
        total += _timed(make_agent(instance, method, rcc, Config(episodes=episodes), memo=memo), episodes).sum()
    print(f"the three agents in turn on one shared memo: {total / 3 / episodes:7.3f} ms/ep on average")
    return 0
