"""Watkins-Q(λ) with eligibility traces, line by line after Alg. 2."""

from __future__ import annotations

from .agent import Agent


class WatkinsQ(Agent):
    name = "watkins-q"

    def episode(self) -> None:
        cfg, env, net = self.config, self.env, self.net
        s = self.random_start()  # c <- random view point; s <- {c}
        views, lambdas = list(s), []
        e = net.trace()  # e <- 0
        r = -1.0
        a, _ = self.epsilon_greedy(s)
        while True:
            # e <- e + ∇q(θ, s, λ*); δ <- r - q(θ, s, λ*)   (one forward pass gives both)
            delta = r - e.add_gradient(self.x(s, a))
            if env.terminal(s):
                # As printed, a terminal state still gets target r = -1: values are -(views), a
                # constant offset that leaves every argmax unchanged.
                e.apply(cfg.learning_rate * delta)
                break
            s_next, view = env.step(s, a)  # c <- NBV(λ*); s <- s ∪ {c}
            views.append(view)
            lambdas.append(cfg.lambdas[a])
            s = s_next
            delta += max(self.q(s, b) for b in range(len(cfg.lambdas)))  # δ <- δ + max_λ q(θ, s, λ)
            e.apply(cfg.learning_rate * delta)  # θ <- θ + α δ e
            a, explored = self.epsilon_greedy(s)
            if explored:
                e.reset()  # exploratory action: cut the trace (Watkins)
            else:
                e.decay(cfg.trace_decay)  # e <- μ_e e
        self.finish_episode(views, lambdas)
