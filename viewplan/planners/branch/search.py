"""The search itself: the depth-first kernel, the threaded :class:`Search` that shares its units
between workers, and :func:`replace_views` (a plan with one view fewer by local search)."""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

import numpy as np
import scipy.sparse as sp
from numba import njit

from .bits import set_bits
from .kernels import add_view, branch_views, gain_after, insert_top, pair_scratch, pair_search
from .lagrange import LAG_AIM, LAG_EPS, LAG_RESTEPS, LAG_STEPS, child_bound, lagrange, list_uncovered, top_views
from .problem import PAIR_STEPS_PER_S, Problem, make_problem, own_weights, pair_overlaps

FOUND, NONE, STOPPED = 1, 0, -1



def search(problem: Problem, k: int, rcc: float, deadline: float, stop: np.ndarray | None = None,
           on_start: Callable[[Search], None] | None = None, resume: Search | None = None) -> tuple[int, list[int]]:
    """(FOUND, views) when k views reach the RCC, (NONE, []) when no k views do (proven), and
    (STOPPED, []) past ``deadline`` (``time.perf_counter()``) or once ``stop[0]`` is set.
    ``on_start`` gets the :class:`Search` before the caller's thread works on it, so that other
    threads may :meth:`Search.work` on it too; ``resume``: see :class:`Search`."""
    p = problem
    job = Search(p, k, p.threshold(rcc), deadline, np.zeros(1, dtype=np.int64) if stop is None else stop, resume)
    if on_start is not None:
        on_start(job)
    job.work()
    status, out = job.result()
    return status, (sorted({int(p.views[v]) for v in out}) if status == FOUND else [])



class Search:
    """A search for k views reaching weight ``thr`` that several threads can share.

    The nodes at depth ``min(2, k - 3)`` are the units of work: every worker walks the same tree
    above them (cheap, and the same in each: a node's state is the same whether or not its
    subtrees were searched) and searches a unit only when no other worker has claimed it. Two
    workers may both claim one unit (they read and write the claim without a lock), which costs
    time, never a subtree. With k < 4 there is one unit, the whole tree. A search made with
    ``resume``, a stopped search for the same k, skips the units that one searched through.

    The search reads no clock: a timer sets ``halt`` at the deadline (a worker that finds a plan
    sets it too). Reading ``time.perf_counter`` from compiled code needs the GIL, and beside the
    portfolio's heuristics (which hold it in their own kernels) waiting for it made a search 1.7x
    slower."""

    def __init__(self, p: Problem, k: int, thr: int, deadline: float, stop: np.ndarray,
                 resume: Search | None = None):
        self.p, self.k, self.thr, self.stop = p, k, thr, stop
        self.unit_depth = min(2, k - 3)
        # 0: free; a worker's number: claimed; minus it: searched through, by that worker
        self.claims = np.zeros(len(p.views) ** max(self.unit_depth, 0), dtype=np.int8)
        if resume is not None and resume.p is p and (resume.k, resume.thr) == (k, thr):
            self.claims[resume.claims < 0] = -127  # a stopped search's finished units are not searched again
        self.halt = np.zeros(1, dtype=np.int64)
        self._cond = threading.Condition()
        self._workers, self._active, self._closed, self._results = 0, 0, False, []
        self._timer = None
        if np.isfinite(deadline):
            self._timer = threading.Timer(max(0.0, deadline - time.perf_counter()), self.halt.fill, (1,))
            self._timer.daemon = True
            self._timer.start()

    def work(self) -> bool:
        """Search the units no other worker has claimed; False (at once) when :meth:`result` was
        called already, when the tree is one unit and another worker has it, or with 126 workers."""
        with self._cond:
            if self._closed or (self._workers and self.unit_depth <= 0) or self._workers == 126:
                return False  # (claims are int8, and -127 marks a resumed search's finished units)
            self._workers += 1
            self._active += 1
            me = self._workers
        try:
            p, out = self.p, np.full(self.k, -1, dtype=np.int64)
            # at RCC 1 fractions of views cover every class: the LP prunes next to nothing there
            # (docs/planning.md)
            steps = LAG_STEPS if self.thr < p.weights.sum() else LAG_STEPS[:0]
            status = _search(self.k, self.thr, int(p.weights.sum()), p.vc_indptr, p.vc_indices, p.cv_indptr,
                             p.cv_indices, p.weights, p.gain0, p.overlap, p.bits, p.merged, p.by_ratio, p.span,
                             self.stop, self.halt, self.claims, me, self.unit_depth, steps, LAG_RESTEPS, out)
            if status == FOUND:
                self.halt[0] = 1  # the others may stop
            with self._cond:
                self._results.append((status, out))
        finally:
            with self._cond:
                self._active -= 1
                self._cond.notify_all()
        return True

    def result(self) -> tuple[int, np.ndarray]:
        """Once the workers still searching are done (no new ones join): FOUND and the (k,) views
        (indices into ``p.views``) when one found a plan, NONE when every unit was searched,
        else STOPPED."""
        with self._cond:
            self._closed = True
            while self._active:
                self._cond.wait()
        if self._timer is not None:
            self._timer.cancel()
        for status, out in self._results:
            if status == FOUND:
                return FOUND, out
        return (NONE if self._results and all(s == NONE for s, _ in self._results) else STOPPED), np.zeros(0)



def replace_views(problem: Problem, views, rcc: float, remove: int, deadline: float,
                  stop: np.ndarray | None = None) -> list[int] | None:
    """Local search by the search itself: some ``remove`` views of the plan ``views`` (original
    indices) replaced by ``remove - 1`` others. For each such subset, in order, the search asks
    whether ``remove - 1`` views cover what the rest of the plan leaves short of the RCC, over
    the classes the rest leaves uncovered. The first plan found, or None when no subset has one
    (or past ``deadline``, or with a view the set-up dropped as dominated)."""
    import itertools

    p = problem
    pos = {int(v): i for i, v in enumerate(p.views)}
    views = [int(v) for v in views]
    if remove < 2 or len(views) < remove or any(v not in pos for v in views):
        return None
    stop = np.zeros(1, dtype=np.int64) if stop is None else stop
    idx = [pos[v] for v in views]
    classes = sp.csr_matrix((np.ones(len(p.cv_indices), dtype=bool), p.cv_indices, p.cv_indptr),
                            shape=(len(p.weights), len(p.views)))
    rank = np.argsort(p.merged)  # each class's place in the merged order
    deg = np.diff(p.cv_indptr).astype(np.float64)
    thr = p.threshold(rcc)
    for drop in itertools.combinations(range(len(idx)), remove):
        if time.perf_counter() > deadline or stop[0]:
            return None
        rest = [idx[i] for i in range(len(idx)) if i not in drop]
        covered = np.zeros(len(p.weights), dtype=bool)
        for v in rest:
            covered[p.vc_indices[p.vc_indptr[v]:p.vc_indptr[v + 1]]] = True
        left = np.flatnonzero(~covered)
        need = thr - int(p.weights[covered].sum())
        if need <= 0:  # the rest is a plan already (prune finds those)
            return sorted(int(p.views[v]) for v in rest)
        if (deg[left] ** 2).sum() > PAIR_STEPS_PER_S * (deadline - time.perf_counter()):
            return None  # its pairwise overlaps alone would outlast the deadline
        sub, w = classes[left], p.weights[left]
        _, overlap = pair_overlaps(sub.indptr.astype(np.int64), sub.indices.astype(np.int64), w, len(p.views),
                                   stop)
        q = make_problem(p.views, sub, w, own_weights(overlap), overlap, np.argsort(rank[left], kind="stable"))
        job = Search(q, remove - 1, need, deadline, stop)
        job.work()
        status, out = job.result()
        if status == FOUND:
            return sorted({int(p.views[v]) for v in rest + list(out)})
        if status == STOPPED:
            return None
    return None



@njit(cache=True, nogil=True)
def _search(k, thr, total, vc_indptr, vc_indices, cv_indptr, cv_indices, w, gain0, overlap, bits, merged, by_ratio,
            span, stop, late, claims, me, unit_depth, lag_steps, lag_resteps, out):
    n_views, n_rows, n_words = len(gain0), len(w), bits.shape[1]
    slack = total - thr
    excluded = np.zeros(n_views, dtype=np.int64)  # depth + 1 of the node that excluded the view; 0: allowed
    ubits = np.zeros(n_words, dtype=np.uint64)
    set_bits(ubits, np.arange(n_rows), n_rows)
    pair = np.zeros(2, dtype=np.int64)
    scratch = pair_scratch(n_views, n_words)
    if k == 1:
        best = np.argmax(gain0)
        if gain0[best] >= thr:
            out[0] = best
            return FOUND
        return NONE
    if k == 2:
        by_degree = merged[np.argsort((cv_indptr[1:] - cv_indptr[:-1])[merged], kind="mergesort")]
        if pair_search(gain0, ubits, -1, thr, slack, excluded, gain0, overlap, bits, w, by_degree, cv_indptr,
                       cv_indices, span, scratch, pair):
            out[:] = pair
            return FOUND
        return NONE
    # nodes with three or more views to go; their children with two to go are priced by pair_search
    cnt = np.zeros(n_rows, dtype=np.int32)
    gain = gain0.copy()
    order = np.zeros((k, n_views), dtype=np.int64)
    n_cand = np.zeros(k, dtype=np.int64)
    pos = np.zeros(k, dtype=np.int64)
    cov = np.zeros(k + 1, dtype=np.int64)
    chosen = np.full(k, -1, dtype=np.int64)
    top = np.zeros(k, dtype=np.int64)
    uncovered = np.zeros(n_rows, dtype=np.int64)
    allowed = np.zeros(n_rows, dtype=np.int64)
    by_allowed = np.zeros(n_rows, dtype=np.int64)
    by_weight = np.zeros(n_rows, dtype=np.int64)  # the uncovered classes in the order of by_ratio
    alt = np.zeros(n_views, dtype=np.int64)
    hist = np.zeros(n_views + 1, dtype=np.int64)
    listed = np.zeros(n_views, dtype=np.bool_)
    taken = np.zeros(n_views, dtype=np.bool_)
    rarest = by_allowed[:0]
    wf = w.astype(np.float64) / total
    # the Lagrangian's state of the node on the stack with m views to go, by m
    n_lag = len(lag_steps)
    theta = np.ones(n_rows)  # the iterate
    lag_theta = np.ones((n_lag, n_rows))  # the best prices' theta
    lag_p = np.zeros((n_lag, n_views))
    lag_base = np.zeros(n_lag)
    lag_on = np.zeros(n_lag, dtype=np.bool_)
    lag_new = np.zeros(n_views)
    lag_new_theta = np.zeros(n_rows)
    lag_iter = np.ones((n_lag, n_rows))  # above the units: each node's own iterate
    theta_aside = np.zeros(n_rows)  # the subtrees' iterate, meanwhile
    price = np.zeros(n_views)
    hits = np.zeros(n_rows, dtype=np.int64)
    direction = np.zeros(n_rows)
    top_v = np.zeros(k, dtype=np.int64)
    top_p = np.zeros(k)
    d, expand, unit, due = 0, True, 0, False
    while True:
        if expand:
            expand = False
            if stop[0] != 0 or late[0] != 0:
                return STOPPED
            m = k - d
            n_unc = list_uncovered(merged, cnt, uncovered)
            if m == 3:
                ubits[:] = 0
                set_bits(ubits, uncovered, n_unc)
            n = 0
            # uncovered classes by their number of allowed views (counting sort); with none, lost
            hist[:] = 0
            lost = 0
            for t in range(n_unc):
                r = uncovered[t]
                a = 0
                for q in range(cv_indptr[r], cv_indptr[r + 1]):
                    if excluded[cv_indices[q]] == 0:
                        a += 1
                allowed[r] = a
                hist[a] += 1
                if a == 0:
                    lost += w[r]
            if lost <= slack:
                start = 0
                for a in range(n_views + 1):
                    h = hist[a]
                    hist[a] = start
                    start += h
                for t in range(n_unc):
                    r = uncovered[t]
                    by_allowed[hist[allowed[r]]] = r
                    hist[allowed[r]] += 1
                rarest = by_allowed[:n_unc]  # at m = 3, what its pairs scan (its children are not expanded)
                # packing: classes whose allowed views are disjoint need one view each, so the
                # m views cover at most the m heaviest of them and leave the rest
                taken[:] = False
                packed, top[:m] = 0, 0
                for t in range(n_unc):
                    r = by_allowed[t]
                    if allowed[r] == 0:
                        continue
                    free = True
                    for q in range(cv_indptr[r], cv_indptr[r + 1]):
                        if taken[cv_indices[q]] and excluded[cv_indices[q]] == 0:
                            free = False
                            break
                    if not free:
                        continue
                    for q in range(cv_indptr[r], cv_indptr[r + 1]):
                        taken[cv_indices[q]] = True
                    packed += w[r]
                    insert_top(top, m, w[r])
                    if lost + packed - top[:m].sum() > slack:
                        lost = slack + 1
                        break
            if lost <= slack:
                # Q: the rarest classes until leaving all of them uncovered breaks the slack
                n, acc = branch_views(by_allowed, n_unc, lost, slack, n_views + 1, allowed, excluded, w, cv_indptr,
                                      cv_indices, listed, order[d])
                if acc <= slack:  # everything reachable fits the slack: k - 1 views would do
                    n = 0
                elif slack > 0:  # the same rule over classes taken by weight per view: keep the fewer views
                    n_w = list_uncovered(by_ratio, cnt, by_weight)
                    n_alt, acc = branch_views(by_weight, n_w, lost, slack, n, allowed, excluded, w, cv_indptr,
                                              cv_indices, listed, alt)
                    if acc > slack and n_alt < n:
                        order[d, :n_alt] = alt[:n_alt]
                        n = n_alt
                        rarest = by_weight[:n_w]
            if m < n_lag:
                lag_on[m] = False
                if n > 0 and lag_steps[m] > 0:
                    if d < unit_depth:  # above the units, from the parent's own iterate (see below)
                        for t in range(n_unc):
                            theta[uncovered[t]] = lag_iter[m + 1, uncovered[t]] if d > 0 and m + 1 < n_lag else 1.0
                    need_f = (thr - cov[d]) / total
                    f, base = lagrange(theta, uncovered, n_unc, wf, excluded, m, lag_steps[m], need_f - LAG_AIM,
                                       vc_indptr, vc_indices, cv_indptr, cv_indices, price, lag_p[m], lag_theta[m],
                                       hits, direction, top_v, top_p)
                    if f < need_f - LAG_EPS:
                        n = 0
                    else:
                        lag_on[m], lag_base[m] = True, base
                        if d < unit_depth:
                            for t in range(n_unc):
                                lag_iter[m, uncovered[t]] = theta[uncovered[t]]
            sub = order[d, :n].copy()
            order[d, :n] = sub[np.argsort(-gain[sub], kind="mergesort")]
            n_cand[d] = n
            pos[d] = 0
            chosen[d] = -1
        if chosen[d] >= 0:  # the sibling tried last: undo it and keep it out of the later ones
            c = chosen[d]
            add_view(c, vc_indptr, vc_indices, cv_indptr, cv_indices, w, cnt, gain, -1)
            excluded[c] = d + 1
            chosen[d] = -1
            due = True
        m = k - d
        nxt = -1
        while pos[d] < n_cand[d]:
            if due and m < n_lag and lag_on[m] and lag_resteps > 0:
                # the child tried last now excluded: better prices may close the node
                n_unc = list_uncovered(merged, cnt, uncovered)
                if d < unit_depth:
                    # above the units, every worker must walk the same tree whichever units it
                    # searched: the node's bounds go on from its own iterate, not the subtrees'
                    for t in range(n_unc):
                        r = uncovered[t]
                        theta_aside[r] = theta[r]
                        theta[r] = lag_iter[m, r]
                need_f = (thr - cov[d]) / total
                f, base = lagrange(theta, uncovered, n_unc, wf, excluded, m, lag_resteps, need_f - LAG_AIM,
                                   vc_indptr, vc_indices, cv_indptr, cv_indices, price, lag_new, lag_new_theta, hits,
                                   direction, top_v, top_p)
                top_views(lag_p[m], excluded, m, top_v, top_p)
                if f < lag_base[m] + top_p[:m].sum():
                    lag_p[m, :] = lag_new
                    lag_base[m] = base
                    for t in range(n_unc):
                        lag_theta[m, uncovered[t]] = lag_new_theta[uncovered[t]]
                if d < unit_depth:  # (the subtrees go on from theirs)
                    for t in range(n_unc):
                        r = uncovered[t]
                        lag_iter[m, r], theta[r] = theta[r], theta_aside[r]
                if f < need_f - LAG_EPS:
                    break
            due = False
            c = order[d, pos[d]]
            pos[d] += 1
            top[:m - 1] = 0
            for u in range(n_views):
                if excluded[u] != 0 or u == c:
                    continue
                insert_top(top, m - 1, gain_after(u, c, gain, gain0, overlap))
            if cov[d] + gain[c] + top[:m - 1].sum() < thr:
                excluded[c] = d + 1
                continue
            if m < n_lag and lag_on[m]:  # the node's prices bound the child's
                if m == 3:  # by the views' prices over the node's classes (c's pairs cost little more)
                    top_views(lag_p[m], excluded, m, top_v, top_p)
                    b = lag_base[m] + lag_p[m, c] + top_p[:m - 1].sum()
                    for j in range(m):
                        if top_v[j] == c:
                            b = lag_base[m] + top_p[:m].sum()
                else:
                    b = child_bound(c, m, lag_base[m], lag_p[m], lag_theta[m], wf, cnt, excluded, vc_indptr,
                                    vc_indices, cv_indptr, cv_indices, price, top_v, top_p)
                if b < (thr - cov[d]) / total - LAG_EPS:
                    excluded[c] = d + 1
                    continue
            if m == 3:  # the child has two views to go: price its pairs without updating the state
                if stop[0] != 0 or late[0] != 0:
                    return STOPPED
                excluded[c] = d + 1  # neither its own partner nor one of the later siblings'
                if pair_search(gain, ubits, c, thr - cov[d] - gain[c], slack, excluded, gain0, overlap, bits, w, rarest,
                               cv_indptr, cv_indices, span, scratch, pair):
                    chosen[d] = c
                    out[:d + 1] = chosen[:d + 1]
                    out[d + 1:] = pair
                    return FOUND
                continue
            if d + 1 == unit_depth:  # a unit: another worker's, or now this one's
                unit += 1
                if claims[unit - 1] != 0 and claims[unit - 1] != me:
                    excluded[c] = d + 1
                    due = True  # as if searched: the tree above the units is every worker's
                    continue
                claims[unit - 1] = me
            nxt = c
            break
        if nxt >= 0:
            cov[d + 1] = cov[d] + add_view(nxt, vc_indptr, vc_indices, cv_indptr, cv_indices, w, cnt, gain, 1)
            chosen[d] = nxt
            d += 1
            expand = True
        else:  # this node is done: the views it excluded are allowed again above it
            for j in range(pos[d]):
                c = order[d, j]
                if excluded[c] == d + 1:
                    excluded[c] = 0
            if d == unit_depth and d > 0:  # the last unit claimed, searched through: -me marks it done
                claims[unit - 1] = -me
            if d == 0:
                return NONE
            d -= 1
