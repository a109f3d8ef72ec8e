"""What the three agents share: configuration, network inputs, ε-greedy choice, bookkeeping."""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np

from .env import State, ViewPlanningEnv
from .mlp import MLP


@dataclass
class Config:
    """Paper defaults (section 5): Λ = {0, 1}, 200 hidden units, μ = 0.5, α = 0.01, 100K episodes."""

    episodes: int = 100_000
    hidden: int = 200
    trace_decay: float = 0.5  # μ_e, the factor eligibility traces decay by each step
    learning_rate: float = 0.01  # α
    epsilon: float = 0.1  # exploration probability while exploring
    explore_episodes: int | None = None  # None: half the episodes for Watkins-Q, none for SARSA and TD
    lambdas: tuple = (0.0, 1.0)
    seed: int = 0

    def to_dict(self) -> dict:
        d = asdict(self)
        d["lambdas"] = list(self.lambdas)
        return d


class Agent:
    """Base: subclasses implement ``episode()`` following their algorithm box."""

    name = "agent"
    uses_actions = True  # Q agents feed the one-hot λ to the network; TD does not

    def __init__(self, env: ViewPlanningEnv, config: Config, net: MLP | None = None):
        self.env, self.config = env, config
        n_in = env.n_views + (len(config.lambdas) if self.uses_actions else 0)
        self.net = net or MLP(n_in, config.hidden, config.seed)
        self.rng = np.random.default_rng(config.seed)
        self.episodes_done = 0
        self.history: list[int] = []  # views per training episode
        self.best_views: list[int] | None = None
        self.best_lambdas: list[float] | None = None

    # -- network inputs: the state bit vector (+ one-hot action), as indices of ones
    def x(self, s: State, a: int | None = None) -> np.ndarray:
        idx = list(s)
        if a is not None:
            idx.append(self.env.n_views + a)
        return np.asarray(idx, dtype=np.int64)

    def q(self, s: State, a: int) -> float:
        return self.net.value(self.x(s, a))

    def greedy_action(self, s: State) -> int:
        """argmax_λ q(s, λ); ties to the first λ (greedy)."""
        return int(np.argmax([self.q(s, a) for a in range(len(self.config.lambdas))]))

    def exploring(self) -> bool:
        n = self.config.explore_episodes
        if n is None:
            n = self.config.episodes // 2 if self.name == "watkins-q" else 0
        return self.episodes_done < n

    def epsilon_greedy(self, s: State) -> tuple[int, bool]:
        """(action, explored): a random λ with probability ε while exploring."""
        if self.exploring() and self.rng.random() <= self.config.epsilon:
            return int(self.rng.integers(len(self.config.lambdas))), True
        return self.greedy_action(s), False

    def random_start(self) -> State:
        return (int(self.rng.choice(self.env.starts)),)

    def finish_episode(self, views: list[int], lambdas: list[float]) -> None:
        self.episodes_done += 1
        self.history.append(len(views))
        if self.best_views is None or len(views) < len(self.best_views):
            self.best_views, self.best_lambdas = list(views), list(lambdas)

    def train(self, episodes: int, callback=None, deadline: float | None = None) -> None:
        """Run ``episodes`` episodes, or fewer when ``time.perf_counter()`` passes ``deadline``."""
        for _ in range(episodes):
            if deadline is not None and time.perf_counter() > deadline:
                break
            self.episode()
            if callback is not None:
                callback(self)

    def episode(self) -> None:
        raise NotImplementedError
