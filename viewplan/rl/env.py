"""The MDP of section 4.1: state = set of chosen views, action = λ ∈ Λ, transition = NBV(λ),
reward -1 per transition, no discount, terminal once the RCC is met.

Transitions are deterministic, so NBV results are memoised by state, and so is whether the
successor is terminal (its coverage is known when the transition is computed: A(s) + gain of the
view). The live cover state is needed only on a cache miss; it is then restored from the
nearest snapshot up the state's first-visit path and advanced by the few views since, so an
episode costs what changed, not the size of the mesh.
"""

from __future__ import annotations

from collections import OrderedDict

import numpy as np

from ..coverage import CoverState, Instance
from ..planners import greedy
from ..planners.record import meets

State = tuple  # sorted tuple of chosen view indices

#: Memory for cover-state snapshots, least recently used dropped first.
SNAPSHOT_BYTES = 1024 * 2**20


class ViewPlanningEnv:
    """Deterministic λ-choice MDP over one planning instance.

    Parameters
    ----------
    instance : Instance
    rcc : float
    lambdas : sequence of float
        Λ, the admissible actions (paper: {0, 1}).
    snapshot_bytes : int
        Memory for cover-state snapshots.
    """

    def __init__(self, instance: Instance, rcc: float, lambdas=(0.0, 1.0), snapshot_bytes: int = SNAPSHOT_BYTES):
        self.instance, self.rcc, self.lambdas = instance, rcc, tuple(float(x) for x in lambdas)
        self.n_views = instance.n_views
        self.starts = np.flatnonzero(instance.view_sizes > 0)
        self._next: dict[State, list] = {}  # state -> (view, successor) per action (None until computed)
        self._terminal: dict[State, bool] = {}
        self._parent: dict[State, tuple[State, int]] = {}  # how a state was first reached
        self._snapshots: OrderedDict[State, CoverState] = OrderedDict()
        self._snapshot_bytes, self._budget = 0, snapshot_bytes
        self._live = instance.state()
        self._live_key: State = ()
        self.hits = self.misses = 0

    def terminal(self, s: State) -> bool:
        done = self._terminal.get(s)
        if done is None:
            self._goto(s)
            done = self._terminal[s] = self._done(self._live.area)
        return done

    def _done(self, area: float) -> bool:
        u = self.instance.coverable_area
        return meets(area / u if u > 0 else 1.0, self.rcc)

    def view(self, s: State, action: int) -> int:
        """The view NBV(Λ[action]) adds to ``s`` (memoised)."""
        return self._transition(s, action)[0]

    def step(self, s: State, action: int) -> tuple[State, int]:
        """The state NBV(Λ[action]) leads to from ``s``, and the view it adds."""
        view, succ = self._transition(s, action)
        return succ, view

    def _transition(self, s: State, action: int) -> tuple[int, State]:
        nxt = self._next.setdefault(s, [None] * len(self.lambdas))
        known = nxt[action]
        if known is not None:
            self.hits += 1
            return known
        self.misses += 1
        self._goto(s)
        live = self._live
        view = greedy.nbv(live, self.lambdas[action])[0]
        succ = tuple(sorted(s + (view,)))
        if succ not in self._terminal:
            self._terminal[succ] = self._done(live.area + live.gain[view])
        self._parent.setdefault(succ, (s, view))
        nxt[action] = (view, succ)
        return view, succ

    def _goto(self, s: State) -> None:
        """Bring the live cover state to ``s``: from the nearest snapshot (or the live state, or the
        empty state) on the path that first reached ``s``, adding the views since."""
        if self._live_key == s:
            return
        path, t = [], s
        while t != self._live_key and t not in self._snapshots and t in self._parent:
            t, v = self._parent[t]
            path.append(v)
        if t == self._live_key:
            pass
        elif t in self._snapshots:
            self._live = self._snapshots[t].copy()
            self._snapshots.move_to_end(t)
        else:  # a state no transition led to (a start, or given from outside): replay it
            self._live, path = self.instance.state(), list(t)[::-1] + path
        for v in reversed(path):
            self._live.add(v)
        self._live_key = s
        self._snapshot(s)

    def _snapshot(self, s: State) -> None:
        if s in self._snapshots:
            return
        copy = self._live.copy()
        self._snapshots[s] = copy
        self._snapshot_bytes += copy.nbytes
        while self._snapshot_bytes > self._budget and len(self._snapshots) > 1:
            _, old = self._snapshots.popitem(last=False)
            self._snapshot_bytes -= old.nbytes

    @property
    def hit_rate(self) -> float:
        total = self.hits + self.misses
        return self.hits / total if total else 0.0
