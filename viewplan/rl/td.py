"""TD(λ) on state values with eligibility traces, line by line after Alg. 3."""

from __future__ import annotations

import numpy as np

from .agent import Agent


class TD(Agent):
    name = "td"
    uses_actions = False

    def v(self, s) -> float:
        return self.net.value(self.x(s))

    def best_successor(self, s) -> tuple[tuple, int, int, float]:
        """argmax over S = {s ∪ NBV(λ) : λ ∈ Λ} of v(s'); ties to the first λ.
        Returns the successor, the index of its λ, the view it adds, and its value."""
        successors = [self.env.step(s, a) for a in range(len(self.config.lambdas))]
        values = [self.v(t) for t, _ in successors]
        k = int(np.argmax(values))
        return successors[k][0], k, successors[k][1], values[k]

    def episode(self) -> None:
        cfg, env, net = self.config, self.env, self.net
        s = self.random_start()
        views, lambdas = list(s), []
        e = net.trace()  # e <- 0
        r = -1.0
        while True:
            delta = r - e.add_gradient(self.x(s))  # e <- e + ∇v(s); δ <- r - v(s)
            if env.terminal(s):
                e.apply(cfg.learning_rate * delta)
                break
            s_next, k, view, value = self.best_successor(s)  # s <- argmax_{s' ∈ S} v(s')
            views.append(view)
            lambdas.append(cfg.lambdas[k])
            s = s_next
            delta += value  # δ <- δ + v(s), the value just compared (θ has not changed since)
            e.apply(cfg.learning_rate * delta)
            e.decay(cfg.trace_decay)  # e <- μ_e e
        self.finish_episode(views, lambdas)
