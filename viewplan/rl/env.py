"""The MDP of section 4.1: state = set of chosen views, action = λ ∈ Λ, transition = NBV(λ),
reward -1 per transition, no discount, terminal once the RCC is met.

Transitions are deterministic, so NBV results are memoised by state; the live cover state
is rebuilt by replaying views only on a cache miss.
"""

from __future__ import annotations

import numpy as np

from ..coverage import Instance
from ..planners import greedy
from ..planners.record import meets

State = tuple  # sorted tuple of chosen view indices


class ViewPlanningEnv:
    """Deterministic λ-choice MDP over one planning instance.

    Parameters
    ----------
    instance : Instance
    rcc : float
    lambdas : sequence of float
        Λ, the admissible actions (paper: {0, 1}).
    """

    def __init__(self, instance: Instance, rcc: float, lambdas=(0.0, 1.0)):
        self.instance, self.rcc, self.lambdas = instance, rcc, tuple(float(x) for x in lambdas)
        self.n_views = instance.n_views
        self.starts = np.flatnonzero(np.diff(instance.seen.indptr) > 0)
        self._next: dict[State, list] = {}  # state -> next view per action (None until computed)
        self._terminal: dict[State, bool] = {}
        self._live = instance.state()
        self._live_set: set[int] = set()
        self._live_key: State = ()
        self.hits = self.misses = 0

    def terminal(self, s: State) -> bool:
        done = self._terminal.get(s)
        if done is None:
            self._goto(s)
            done = self._terminal[s] = meets(self._live.coverage, self.rcc) or not (self._live.fresh > 0).any()
        return done

    def view(self, s: State, action: int) -> int:
        """The view NBV(Λ[action]) adds to ``s`` (memoised)."""
        nxt = self._next.setdefault(s, [None] * len(self.lambdas))
        view = nxt[action]
        if view is None:
            self.misses += 1
            self._goto(s)
            view = nxt[action] = greedy.nbv(self._live, self.lambdas[action])[0]
        else:
            self.hits += 1
        return view

    def step(self, s: State, action: int) -> tuple[State, int]:
        """The state NBV(Λ[action]) leads to from ``s``, and the view it adds."""
        view = self.view(s, action)
        return tuple(sorted(s + (view,))), view

    def _goto(self, s: State) -> None:
        """Bring the live cover state to ``s``: add the missing views, or replay from empty."""
        if self._live_key == s:
            return
        if not self._live_set.issubset(s):
            self._live, self._live_set = self.instance.state(), set()
        for v in s:
            if v not in self._live_set:
                self._live.add(v)
                self._live_set.add(v)
        self._live_key = s

    @property
    def hit_rate(self) -> float:
        total = self.hits + self.misses
        return self.hits / total if total else 0.0
