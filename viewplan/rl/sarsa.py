"""SARSA(λ) with eligibility traces: the on-policy counterpart of Alg. 2 (no max, no trace cut)."""

from __future__ import annotations

from .agent import Agent


class Sarsa(Agent):
    name = "sarsa"

    def episode(self) -> None:
        cfg, env, net = self.config, self.env, self.net
        s = self.random_start()
        views, lambdas = list(s), []
        e = net.trace()  # e <- 0
        r = -1.0
        a, _ = self.epsilon_greedy(s)
        while True:
            delta = r - e.add_gradient(self.x(s, a))  # e <- e + ∇q(s, a); δ <- r - q(s, a)
            if env.terminal(s):
                e.apply(cfg.learning_rate * delta)
                break
            s_next, view = env.step(s, a)
            views.append(view)
            lambdas.append(cfg.lambdas[a])
            a_next, _ = self.epsilon_greedy(s_next)  # on-policy: the action actually taken next
            delta += self.q(s_next, a_next)  # δ <- δ + q(s', a')
            e.apply(cfg.learning_rate * delta)
            e.decay(cfg.trace_decay)  # always decay, never cut
            s, a = s_next, a_next
        self.finish_episode(views, lambdas)
