"""The MDP of section 4.1: state = set of chosen views, action = λ ∈ Λ, transition = NBV(λ),
reward -1 per transition, no discount, terminal once the RCC is met.

Transitions are deterministic and depend neither on the agent nor on the RCC, so they are
memoised once per instance and Λ (:func:`transitions`) and shared by every environment on it:
the three agents of a report, both protocols, every RCC. With each state its covered area is
kept (known when the transition is computed: A(s) + gain of the view), so a terminal check at
any RCC never touches a cover state. The live cover state is needed only on a cache miss; it is
then restored from the nearest compact snapshot up the state's first-visit path and advanced by
the few views since, so an episode costs what changed, not the size of the mesh.
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

from ..coverage import Instance, Snapshot, relative
from ..planners import greedy
from ..planners.record import meets

State = tuple  # sorted tuple of chosen view indices

#: Memory for cover-state snapshots per instance, least recently used dropped first.
SNAPSHOT_BYTES = 1024 * 2**20
#: Memory for the memoised transitions per instance; past it they are all forgotten (and recomputed
#: when needed), so a long run on a mesh with long episodes stays bounded.
STATE_BYTES = 2048 * 2**20


class Transitions:
    """NBV(λ) from every state reached so far, for one instance and Λ.

    Parameters
    ----------
    instance : Instance
    lambdas : tuple of float
    snapshot_bytes : int
        Memory for cover-state snapshots (each F / 8 + 24 V bytes).
    state_bytes : int
        Memory for the transitions (about 8 bytes per view of each state, plus 550).
    """

    def __init__(self, instance: Instance, lambdas: tuple, snapshot_bytes: int = SNAPSHOT_BYTES,
                 state_bytes: int = STATE_BYTES):
        self.instance, self.lambdas = instance, lambdas
        self._next: dict[State, list] = {}  # state -> (view, successor) per action (None until computed)
        self._cover: dict[State, tuple[float, int]] = {}  # state -> covered area A(s) and covered faces
        self._parent: dict[State, tuple[State, int]] = {}  # how a state was first reached
        self._snapshots: OrderedDict[State, Snapshot] = OrderedDict()
        self._snapshot_bytes, self._budget = 0, snapshot_bytes
        self._state_bytes, self._state_budget = 0, state_bytes
        self.forgotten = 0  # times the transitions were dropped at the budget
        self._live = instance.state()
        self._live_key: State = ()
        self._lock = threading.Lock()  # one live cover state per instance, whoever trains on it

    def cover(self, s: State) -> tuple[float, int]:
        """(A(s), faces covered by s)."""
        a = self._cover.get(s)
        if a is None:
            with self._lock:
                self._goto(s)
                a = self._cover[s] = (self._live.area, self._live.n_covered)
        return a

    def transition(self, s: State, action: int) -> tuple[tuple[int, State], bool]:
        """((view, successor), whether it was memoised) for NBV(Λ[action]) from ``s``."""
        nxt = self._next.get(s)
        if nxt is not None and nxt[action] is not None:
            return nxt[action], True
        with self._lock:
            nxt = self._next.setdefault(s, [None] * len(self.lambdas))
            if nxt[action] is None:
                self._goto(s)
                live = self._live
                view = greedy.nbv(live, self.lambdas[action])[0]
                succ = tuple(sorted(s + (view,)))
                self._cover.setdefault(succ, (live.area + live.gain[view], live.n_covered + int(live.fresh[view])))
                self._parent.setdefault(succ, (s, view))
                nxt[action] = (view, succ)
                self._state_bytes += 8 * len(succ) + 550  # the tuple and its entries in the three maps
                if self._state_bytes > self._state_budget:
                    self._forget()
        return nxt[action], False

    def _forget(self) -> None:
        """Drop every memoised transition. Snapshots stay (their own budget bounds them); a state
        without a recorded path is then rebuilt from its snapshot or from empty."""
        self._next.clear()
        self._cover.clear()
        self._parent.clear()
        self._state_bytes = 0
        self.forgotten += 1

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
            self._live.load(self._snapshots[t])
            self._snapshots.move_to_end(t)
        else:  # a state no transition led to (a start, or given from outside): replay it
            self._live, path = self.instance.state(), list(t)[::-1] + path
        for v in reversed(path):
            self._live.add(v)
        self._live_key = s
        if s not in self._snapshots:
            snap = self._snapshots[s] = self._live.snapshot()
            self._snapshot_bytes += snap.nbytes
            while self._snapshot_bytes > self._budget and len(self._snapshots) > 1:
                _, old = self._snapshots.popitem(last=False)
                self._snapshot_bytes -= old.nbytes


def transitions(instance: Instance, lambdas) -> Transitions:
    """The memo of ``instance`` under Λ, made on first use. It is kept on the instance (a weak map
    would never let go: the memo refers to its instance), so it lives and dies with it."""
    lambdas = tuple(float(x) for x in lambdas)
    per_instance = instance.__dict__.setdefault("_transitions", {})
    if lambdas not in per_instance:
        per_instance[lambdas] = Transitions(instance, lambdas)
    return per_instance[lambdas]


class ViewPlanningEnv:
    """Deterministic λ-choice MDP over one planning instance at one RCC.

    Parameters
    ----------
    instance : Instance
    rcc : float
    lambdas : sequence of float
        Λ, the admissible actions (paper: {0, 1}).
    memo : Transitions, optional
        Where transitions are memoised; by default the one shared on ``instance`` and Λ.
    """

    def __init__(self, instance: Instance, rcc: float, lambdas=(0.0, 1.0), memo: Transitions | None = None):
        self.instance, self.rcc, self.lambdas = instance, rcc, tuple(float(x) for x in lambdas)
        self.n_views = instance.n_views
        self.starts = np.flatnonzero(instance.view_sizes > 0)
        self.memo = memo or transitions(instance, self.lambdas)
        self.hits = self.misses = 0

    def terminal(self, s: State) -> bool:
        return meets(relative(self.instance, *self.memo.cover(s)), self.rcc)

    def view(self, s: State, action: int) -> int:
        """The view NBV(Λ[action]) adds to ``s`` (memoised)."""
        return self.step(s, action)[1]

    def step(self, s: State, action: int) -> tuple[State, int]:
        """The state NBV(Λ[action]) leads to from ``s``, and the view it adds."""
        (view, succ), known = self.memo.transition(s, action)
        if known:
            self.hits += 1
        else:
            self.misses += 1
        return succ, view

    @property
    def hit_rate(self) -> float:
        total = self.hits + self.misses
        return self.hits / total if total else 0.0
