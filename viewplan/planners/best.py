"""``best``: a portfolio under one time limit, returning the smallest plan found and a proven bound.

Components, cheapest first, each seeing the deadline:

1. the greedy family (greedy, alternating-λ, textbook greedy);
2. a beam search over λ sequences (the paper's action space, Λ = {0, 1}) from the best starts;
3. multistart greedy (NBV(0) from every single-view start);
4. local search on the best plan: drop redundant views, replace any two views by one, then
   re-cover after removing three or four (:mod:`.local`);
5. the exact solver (:mod:`.exact`), warm-started with the best plan, for the rest of the time;
   below RCC 1, while the branch and bound's search is within :data:`FAR_GAP` views of the plan,
   this thread first works on that search beside it (the two share its subtrees).

Beside them, on the second core from the start, a branch and bound over view sets
(:mod:`.branch`) proves k views too few for k = 1, 2, ... and stops at the first k that reaches
the RCC (an optimal plan) or at the best plan's size (proven optimal), from the counting bound
(:func:`.bounds.counting`) up; when it stalls far below
the best plan and the LP proves more, that core runs the exact solver without a warm start
instead. The bound is the larger of its k and the exact solver's (its MILP dual bound, or the LP
bound when it cannot finish), and never less than the counting bound. ``history`` records (seconds, best views,
bound) at every improvement.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np

from ..coverage import Instance
from ..errors import ViewplanError
from . import branch, exact, heuristic
from .bounds import counting
from .local import beam, cover_with_fewer, multistart, two_for_one
from .prune import coverage_of, prune
from .record import Plan, meets

#: Share of the time limit the heuristics may use before the exact solver gets the rest.
HEURISTIC_SHARE = 0.35
#: The branch and bound is skipped when its pairwise overlaps (sum over face classes of the squared
#: number of views seeing them) would cost more than this many steps: many candidates on a big mesh.
BRANCH_MAX_PAIR_STEPS = 4e9
#: ... and when they would take more than a tenth of the time limit (at about 1e9 steps a second),
#: or with more candidates than this (its two V x V overlap tables: 144 MB at 3,000).
BRANCH_PAIR_STEPS_PER_S = 1e8
BRANCH_MAX_VIEWS = 3000
#: A search for k that runs this share of the time limit while the best plan has at least
#: FAR_GAP views more than k (so that even two more proofs leave it over one view above the bound)
#: asks the LP relaxation (given as long, at least 1 s). When the LP proves more than the search
#: is trying to, the search hands its core to a second exact solver, one without the warm start
#: (HiGHS's MIP times vary widely with its start); otherwise it searches on.
STALL_SHARE = 0.05
FAR_GAP = 3
#: (view, face) pairs per second that the boundary structures of NBV (λ > 0) are built from (1.3M
#: faces x 500 views, 30M pairs: 6 s); alternating-λ and the beam search need them, and are skipped
#: when the build would outlast the heuristics' share of the time limit.
EDGE_PAIRS_PER_S = 5e6


class _Best:
    def __init__(self, t0: float, progress: Callable[[dict], None] | None, bound: int = 1):
        self.t0, self.progress = t0, progress
        self.views: list[int] | None = None
        self.found_by, self.bound = "", bound
        self.history: list[list] = []
        self.lock = threading.Lock()  # the branch and bound reports from its own thread
        self.exact_optimal, self.lp_bound, self.stats = False, None, {}
        self.notes: list[str] = []
        self.problem = None  # the branch and bound's set-up, once its thread has made it
        self.search: branch.Search | None = None  # the branch and bound's search under way, if any
        self._lp, self._lp_lock = None, threading.Lock()
        # set once the plan is proven optimal: the searches and local search that read it stop
        self.stop = np.zeros(1, dtype=np.int64)

    # The bound never passes the best plan's size: at RCC 1 the branch and bound demands every face,
    # while a heuristic plan that the float test's slack let skip a sliver face is still a plan.
    def offer(self, views, name: str) -> None:
        with self.lock:
            if views and (self.views is None or len(views) < len(self.views)):
                self.views, self.found_by = list(views), name
                self.bound = min(self.bound, len(views))
                self._record()

    def lp(self, instance: Instance, rcc: float, deadline: float, seconds: float) -> int:
        """The LP relaxation's bound, given ``seconds`` (at least 1 s) once per run, as it does not
        depend on the plan; either thread may ask, the second waits for the first's answer."""
        with self._lp_lock:
            if self._lp is None:
                seconds = max(seconds, 1.0)
                self._lp = exact.solve(instance, rcc, seconds, deadline=min(deadline, time.perf_counter() + seconds),
                                       stop=self.proven, lp_only=True).lower_bound
                self.bound_at_least(self._lp)
            return self._lp

    def proven(self) -> bool:
        return bool(self.views) and len(self.views) <= self.bound

    def bound_at_least(self, bound: int) -> None:
        with self.lock:
            if self.views:
                bound = min(bound, len(self.views))
            if bound > self.bound:
                self.bound = bound
                self._record()

    def _record(self) -> None:
        if not self.views:  # a bound proven before any plan is recorded with the first plan
            return
        if self.proven():
            self.stop[0] = 1
        n = len(self.views)
        self.history.append([round(time.perf_counter() - self.t0, 4), n, self.bound])
        if self.progress is not None:
            self.progress({"stage": "planning", "episode": 0, "total": 0, "current_views": n, "best_views": n})


def branch_and_bound(instance: Instance, rcc: float, best: _Best, deadline: float, stop: np.ndarray,
                     stall: float = float("inf")) -> None:
    """Prove k views too few for k = best.bound, best.bound + 1, ... (each proof raises the bound)
    until k views reach the RCC (that plan is optimal) or k reaches the best plan (it is optimal);
    stops at ``deadline`` or once ``stop[0]`` is set. A search for k that runs ``stall`` seconds
    while the best plan is :data:`FAR_GAP` or more views above k asks the LP (for as long, at least
    1 s): a bound above k gives this thread to the exact solver without a warm start until
    ``deadline``; otherwise the search goes on, to ``deadline``."""
    problem = best.problem = branch.prepare(instance, stop)
    k, patient = best.bound, False
    while problem is not None and not stop[0] and not (best.views and k >= len(best.views)):
        limit = min(deadline, time.perf_counter() + stall) if not patient and _far(best, k) else deadline
        status, views = branch.search(problem, k, rcc, limit, stop, on_start=lambda job: setattr(best, "search", job),
                                      resume=best.search)  # after a stall, the units searched are not redone
        if status == branch.NONE:
            best.bound_at_least(k + 1)
            k = max(k + 1, best.bound)
            continue
        if status == branch.STOPPED and limit < deadline and not stop[0]:
            if _far(best, k):  # the heuristics have not come closer meanwhile
                if best.lp(instance, rcc, deadline, stall) > k:
                    if not best.proven():
                        _exact(instance, rcc, best, deadline, None)
                    return
            patient = True  # search on, to the deadline
            continue
        if status == branch.FOUND and meets(coverage_of(instance, views), rcc):
            best.offer(views, "branch-and-bound")
            best.bound_at_least(k)
        return


def _far(best: _Best, k: int) -> bool:
    """Whether even two more proofs after k would leave the plan over one view above the bound."""
    return bool(best.views) and len(best.views) - k >= FAR_GAP


def _exact(instance: Instance, rcc: float, best: _Best, deadline: float, warm_start: list[int] | None) -> None:
    """The exact solver until ``deadline`` (or until ``best`` is proven), its plan and bound offered."""
    result = exact.solve(instance, rcc, deadline - time.perf_counter(), warm_start=warm_start, deadline=deadline,
                         stop=best.proven)
    best.lp_bound, best.stats = result.lp_bound, result.stats
    if result.views and meets(coverage_of(instance, result.views), rcc):
        best.offer(result.views, "exact")
    if best.views:
        best.bound_at_least(min(result.lower_bound, len(best.views)))
        best.exact_optimal |= result.optimal and len(best.views) <= len(result.views or best.views)


def _pair_steps(instance: Instance) -> float:
    seen_by = instance.face_view_counts.astype(np.float64)
    return float((seen_by**2).sum())


def plan_best(instance: Instance, rcc: float, time_limit: float, beam_width: int,
              progress: Callable[[dict], None] | None = None) -> Plan:
    """The smallest plan the portfolio finds within ``time_limit`` seconds, with a proven bound."""
    t0 = time.perf_counter()
    deadline = t0 + time_limit
    heuristic_deadline = t0 + HEURISTIC_SHARE * time_limit
    best = _Best(t0, progress, counting(instance, rcc))
    stop, failed = best.stop, []
    worker = None
    if (instance.n_views <= BRANCH_MAX_VIEWS
            and _pair_steps(instance) <= min(BRANCH_MAX_PAIR_STEPS, BRANCH_PAIR_STEPS_PER_S * time_limit)):
        def run_branch():
            try:
                branch_and_bound(instance, rcc, best, deadline, stop, STALL_SHARE * time_limit)
            except Exception as exc:  # a cancellation is re-raised in the caller's thread
                failed.append(exc)

        worker = threading.Thread(target=run_branch, name="viewplan-branch", daemon=True)
        worker.start()
    try:
        _portfolio(instance, rcc, best, deadline, heuristic_deadline, beam_width, stop, worker)
        if worker is not None and not best.proven():  # the search may still prove it in the time left
            worker.join(max(0.0, deadline - time.perf_counter()))
    finally:
        stop[0] = 1
        if worker is not None:  # it stops within a few hundred nodes, or at the end of its set-up
            worker.join(max(0.2, deadline + 0.05 * time_limit - time.perf_counter()))
    notes = best.notes + ([f"reductions: {best.stats}"] if best.stats else [])
    if failed:
        if isinstance(failed[0], ViewplanError):
            raise failed[0]
        notes.append(f"branch and bound failed ({type(failed[0]).__name__}); the other components' plan stands")
    n = len(best.views or [])
    optimal = bool(best.exact_optimal or (n and best.bound >= n))
    if optimal:
        best.bound_at_least(n)
    with best.lock:  # a late report from the search, if any, changes nothing returned
        best.progress = None
        views, bound, found_by = list(best.views or []), best.bound, best.found_by
        history = [list(h) for h in best.history]
    return Plan(method="best", views=views, coverage=coverage_of(instance, views), rcc=rcc,
                n_candidates=instance.n_views, seconds=time.perf_counter() - t0, optimal=optimal,
                lower_bound=bound, lp_bound=best.lp_bound, found_by=found_by, history=history,
                params={"time_limit": time_limit, "beam_width": beam_width}, trace=notes)


def _portfolio(instance: Instance, rcc: float, best: _Best, deadline: float, heuristic_deadline: float,
               beam_width: int, stop: np.ndarray, worker: threading.Thread | None) -> None:
    """The heuristics, local search and the exact solver in turn, each reporting to ``best``
    (below RCC 1 the branch and bound's search, ``worker``, first: :func:`_help`)."""
    boundary = _boundary_affordable(instance, heuristic_deadline)
    for name in ("greedy", "alternating", "textbook-greedy") if boundary else ("greedy", "textbook-greedy"):
        p = heuristic(instance, name, rcc, deadline if name == "greedy" else heuristic_deadline)
        if meets(p.coverage, rcc):
            best.offer(p.views, name)
    if not boundary:
        best.notes.append(f"alternating-λ and the beam search skipped: building the boundary structures of "
                          f"{instance.seen.nnz} (view, face) pairs would outlast the heuristics' share of the time")
    steps = [(f"beam-{beam_width}", lambda: beam(instance, rcc, beam_width, heuristic_deadline) if boundary else None),
             ("multistart-greedy", lambda: multistart(instance, rcc, heuristic_deadline)),
             ("+prune", lambda: prune(instance, best.views, rcc, deadline=deadline)),
             ("+swap", lambda: two_for_one(instance, best.views, rcc, heuristic_deadline)),
             ("+recover", lambda: cover_with_fewer(instance, best.problem, best.views, rcc, heuristic_deadline, stop)
              if best.problem is not None else None)]
    for name, step in steps:
        if best.proven():  # one view always is a proven optimum: nothing can beat it
            break
        if name.startswith("+") and not best.views:
            continue
        best.offer(step(), best.found_by + name if name.startswith("+") else name)
    if deadline - time.perf_counter() > 0.05 and best.views and not best.proven():
        if rcc < 1.0 and worker is not None:
            _help(instance, rcc, best, deadline, worker, STALL_SHARE * (deadline - best.t0))
        else:
            _exact(instance, rcc, best, deadline, best.views)


def _boundary_affordable(instance: Instance, deadline: float) -> bool:
    """Whether NBV's boundary structures are built, or would be by ``deadline`` (at
    :data:`EDGE_PAIRS_PER_S`)."""
    return instance.has_boundary or instance.seen.nnz / EDGE_PAIRS_PER_S < deadline - time.perf_counter()


def _help(instance: Instance, rcc: float, best: _Best, deadline: float, worker: threading.Thread,
          lp_seconds: float) -> None:
    """Below RCC 1: work on the branch and bound's searches beside its thread while they are within
    FAR_GAP views of the plan and the LP (given ``lp_seconds``) proves no more than they try to:
    there the search decides. The exact solver, warm-started, once either fails or the search's
    thread is done (walkman at RCC 0.99: its LP bound is the optimum, 14 views)."""
    joined = None
    while not best.proven() and time.perf_counter() < deadline:
        job = best.search
        if job is not None and job is not joined:
            if _far(best, job.k) or best.lp(instance, rcc, deadline, lp_seconds) > job.k:
                break
            joined = job
            job.work()
        elif not worker.is_alive():
            break
        else:
            time.sleep(0.01)  # the search for the next k is being set up
    if deadline - time.perf_counter() > 0.05 and not best.proven():
        _exact(instance, rcc, best, deadline, best.views)
