"""Branch and bound over views: can k views reach the RCC? A plan when yes, a proof when no.

The MILP's LP relaxation is weak on partial cover (RCC < 1: fractional views cover a little of
everything), so it rarely proves that one view fewer than the plan cannot reach the target. For
the small plans typical of such RCCs, a depth-first search over view sets does, using four facts:

- **branching**: some set Q of uncovered face classes weighs more than the area the RCC may leave
  uncovered (the slack), so a complete plan has a view on one of them; branch over those views,
  the sibling tried first excluded from the later ones (at RCC 1 one class is enough: set cover);
- **bound**: a view u added after the chosen set S and a view c adds at most
  ``gain(u | S) - w(u ∩ c ∩ uncovered)``, and that overlap is at least the pair's whole overlap
  ``w(u ∩ c)`` minus what S already covers of u or of c (submodularity; the pairwise overlaps are
  computed once);
- **last two views by the same rule**: with two views to go, the first runs over the views of the
  rarest uncovered classes and its partner over those of the rarest classes it leaves (below RCC 1
  over all views, by bound), each priced by bit sets over the uncovered classes, without updating
  the state. A word's set bits times its lightest and heaviest class weight bound what it holds
  (one popcount each, classes sorted by weight); most pairs are decided by those bounds alone;
- **the LP relaxation's bound, by its Lagrangian dual**, below RCC 1 at nodes with 3 to 8 views
  to go and for their children (:func:`_lagrange`, :func:`_child_bound`): prices on the uncovered classes bound
  what the remaining views add. The LP lets fractional views cover a little of everything, so at
  the root it proves little (turbine_rotor: 5 fractional views reach RCC 0.99, 7 are needed), but
  with a few views chosen it is far tighter than the sum of the best gains, and it prunes most
  nodes with 3 or 4 views to go outright.

Weights are integers (areas scaled so the total is 2^52, at least 1 each): the search is exact and
a proof of "no" is not at the mercy of float summation order. The Lagrangian bound alone is summed
in floats, and prunes only below the need by a margin (:data:`LAG_EPS` of the total) far above
their rounding. Plans it finds are re-checked in floats.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from llvmlite import ir
from numba import njit, types
from numba.extending import intrinsic

from ..coverage import Instance
from .record import RCC_TOLERANCE
from .reductions import merge_identical

FOUND, NONE, STOPPED = 1, 0, -1
#: Subgradient steps of the Lagrangian bound (:func:`_lagrange`, below RCC 1) at a node with m
#: views to go, by m (none at m < 3, where pairs are priced exactly, or past the end)...
LAG_STEPS = np.array([0, 0, 0, 5, 12, 12, 12, 12, 12], dtype=np.int64)
#: ... and after each child searched, with that child excluded, from the last iterate rather than
#: the best one (docs/planning.md has the measurements).
LAG_RESTEPS = 3
#: Polyak's steps aim this share of the total below the need; the direction keeps LAG_BETA of the
#: last one (fewer steps than plain subgradients, docs/planning.md); a bound prunes only below the need by
#: LAG_EPS of the total (float sums of at most a few 10^5 terms err by far less).
LAG_AIM, LAG_BETA, LAG_EPS = 0.002, 0.3, 1e-9
#: Steps of `_pair_overlaps` (a class seen by d views costs d^2) per second, measured at about 1e9.
PAIR_STEPS_PER_S = 1e9


@intrinsic
def _popcount(typingctx, word):
    """Set bits of a uint64 (LLVM's ctpop: one instruction on CPUs that have it)."""
    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])
    return types.uint64(types.uint64), codegen


@intrinsic
def _trailing_zeros(typingctx, word):
    """Index of the lowest set bit of a nonzero uint64 (LLVM's cttz)."""
    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 1))
    return types.uint64(types.uint64), codegen


@dataclass
class Problem:
    """Face classes x views as integer weights, bit sets and pairwise overlaps."""

    views: np.ndarray  # (V',) original indices of the views searched over
    vc_indptr: np.ndarray  # CSR view -> classes
    vc_indices: np.ndarray
    cv_indptr: np.ndarray  # CSR class -> views
    cv_indices: np.ndarray
    weights: np.ndarray  # (R,) int64 class areas, summing to about 2^52
    gain0: np.ndarray  # (V',) int64 weight each view sees
    overlap: np.ndarray  # (V', V') int64 w(a ∩ b), 0 on the diagonal
    bits: np.ndarray  # (V', ceil(R / 64)) uint64 classes each view sees
    span: np.ndarray  # (2, ceil(R / 64)) int64 lightest and heaviest class weight in each word
    merged: np.ndarray  # (R,) classes in their merged order, in which the search takes ties
    by_ratio: np.ndarray  # (R,) classes in the order of :func:`_ratio_order`

    def threshold(self, rcc: float) -> int:
        """Integer weight a plan must reach. At RCC 1, every class (as the MILP's set cover: the
        float test's relative slack would let a plan skip a sliver face). Below, the float test's
        target (as the MILP's), less R units: rounding moves each weight by under one unit, so
        no plan that meets the RCC falls below."""
        if rcc >= 1.0:
            return int(self.weights.sum())
        return int(np.ceil(rcc * (1 - RCC_TOLERANCE) * 2.0**52)) - len(self.weights)


def prepare(instance: Instance, stop: np.ndarray | None = None) -> Problem | None:
    """Merge faces seen by the same views, drop dominated views (neither changes the optimum at any
    RCC) and build the search's arrays; None when ``stop[0]`` was set meanwhile."""
    faces = np.flatnonzero(instance.coverable)
    rows = instance.seen_csc[:, faces].T.tocsr()
    rows, areas, _ = merge_identical(rows, instance.mesh.face_areas[faces])
    w = np.maximum(1, np.floor(areas * (2.0**52 / areas.sum()))).astype(np.int64)  # a sliver still counts
    views = np.arange(instance.n_views)
    stop = np.zeros(1, dtype=np.int64) if stop is None else stop
    dropped = _drop_dominated(rows, w, views, stop)
    if dropped is None:
        return None
    rows, w, views, overlap, gain0 = dropped
    # heaviest classes in the first words: checks that sum missed weight up to the slack stop
    # sooner; the search still takes classes in their merged order (its ties, and so its plans)
    heavy = np.argsort(-w, kind="stable")
    rows, w = rows[heavy], w[heavy]
    merged = np.empty_like(heavy)
    merged[heavy] = np.arange(len(heavy))
    return _problem(views, rows, w, gain0, overlap, merged)


def _problem(views, rows: sp.csr_matrix, w, gain0, overlap, merged) -> Problem:
    """The search's arrays from the classes x views matrix and the weights and overlaps."""
    n_rows, n_views = rows.shape
    cols = rows.T.tocsr()
    cols.sort_indices()
    bits = np.zeros((n_views, (n_rows + 63) // 64), dtype=np.uint64)
    view_of = np.repeat(np.arange(n_views), np.diff(cols.indptr))
    one_bits = np.left_shift(np.uint64(1), (cols.indices & 63).astype(np.uint64))
    np.bitwise_or.at(bits, (view_of, cols.indices >> 6), one_bits)
    i64 = np.int64
    padded = np.concatenate([w, np.full(-n_rows % 64, w.min(initial=0))]).reshape(-1, 64)
    span = np.stack([padded.min(axis=1), padded.max(axis=1)]).astype(i64)
    vc_indptr, vc_indices = cols.indptr.astype(i64), cols.indices.astype(i64)
    cv_indptr, cv_indices = rows.indptr.astype(i64), rows.indices.astype(i64)
    return Problem(views, vc_indptr, vc_indices, cv_indptr, cv_indices, w, gain0, overlap, bits, span,
                   merged.astype(i64),
                   _ratio_order(vc_indptr, vc_indices, cv_indptr, cv_indices, w.astype(np.float64), n_views))


@njit(cache=True, nogil=True)
def _ratio_order(vc_indptr, vc_indices, cv_indptr, cv_indices, w, n_views):
    """(R,) classes in the order a greedy takes them to reach a weight with few views: next, the
    class whose views not yet listed are fewest per unit of weight (lowest index among ties).

    Below RCC 1 the search branches over the views of uncovered classes that outweigh the slack;
    the fewer those views, the smaller the tree. Taking the rarest classes first ignores weight,
    and on the shared meshes at RCC 0.99 lists 2-4x more views than this order at the root.
    An indexed heap: a class's key only falls (as its views get listed), so it only moves up."""
    n_rows = len(w)
    # views of each class not yet listed (a slice difference: np.diff is slow for numba to compile)
    fresh = (cv_indptr[1:] - cv_indptr[:-1]).astype(np.float64)
    key = fresh / w
    heap = np.arange(n_rows)
    pos = np.arange(n_rows)
    for i in range(n_rows // 2 - 1, -1, -1):
        _sift_down(heap, pos, key, i, n_rows)
    listed = np.zeros(n_views, dtype=np.bool_)
    out = np.empty(n_rows, dtype=np.int64)
    for n in range(n_rows):
        r = heap[0]
        out[n] = r
        heap[0] = heap[n_rows - 1 - n]
        pos[heap[0]] = 0
        pos[r] = -1
        _sift_down(heap, pos, key, 0, n_rows - 1 - n)
        for q in range(cv_indptr[r], cv_indptr[r + 1]):
            u = cv_indices[q]
            if listed[u]:
                continue
            listed[u] = True
            for p in range(vc_indptr[u], vc_indptr[u + 1]):
                c = vc_indices[p]
                if pos[c] >= 0:
                    fresh[c] -= 1.0
                    key[c] = fresh[c] / w[c]
                    _sift_up(heap, pos, key, pos[c])
    return out


@njit(cache=True, nogil=True, inline="always")
def _before(key, a, b):
    return key[a] < key[b] or (key[a] == key[b] and a < b)


@njit(cache=True, nogil=True)
def _sift_up(heap, pos, key, i):
    while i > 0:
        parent = (i - 1) >> 1
        if not _before(key, heap[i], heap[parent]):
            break
        heap[i], heap[parent] = heap[parent], heap[i]
        pos[heap[i]], pos[heap[parent]] = i, parent
        i = parent


@njit(cache=True, nogil=True)
def _sift_down(heap, pos, key, i, size):
    while True:
        first, left = i, 2 * i + 1
        if left < size and _before(key, heap[left], heap[first]):
            first = left
        if left + 1 < size and _before(key, heap[left + 1], heap[first]):
            first = left + 1
        if first == i:
            break
        heap[i], heap[first] = heap[first], heap[i]
        pos[heap[i]], pos[heap[first]] = i, first
        i = first


def _drop_dominated(rows: sp.csr_matrix, w: np.ndarray, views: np.ndarray, stop: np.ndarray):
    """Drop views whose classes another view also sees (the lower index kept among equals), merge the
    classes that differed only in them; the kept views' pairwise overlaps w(a ∩ b) and each one's
    own weight (the overlaps' diagonal, which is then zeroed)."""
    rows.sort_indices()
    indptr, indices = rows.indptr.astype(np.int64), rows.indices.astype(np.int64)
    counts, overlap = _pair_overlaps(indptr, indices, w, rows.shape[1], stop)
    if stop[0]:
        return None
    size = np.diag(counts).copy()
    idx = np.arange(len(size))
    inside = (counts == size[:, None]) & (idx[:, None] != idx[None, :])  # [a, b]: a ⊆ b
    smaller = (size[:, None] < size[None, :]) | ((size[:, None] == size[None, :]) & (idx[:, None] > idx[None, :]))
    keep = ~((inside & smaller).any(axis=1) | (size == 0))
    own = _own_weights(overlap)
    if keep.all():
        return rows, w, views, overlap, own
    # a kept view sees all or none of the classes merged here, so its own weight is unchanged
    rows, merged, _ = merge_identical(rows[:, keep], w.astype(np.float64))
    return rows, np.rint(merged).astype(np.int64), views[keep], overlap[np.ix_(keep, keep)], own[keep]


def _own_weights(overlap: np.ndarray) -> np.ndarray:
    """Each view's own weight: the overlaps' diagonal, which is then zeroed in place."""
    own = np.diag(overlap).copy()
    np.fill_diagonal(overlap, 0)
    return own


@njit(cache=True, nogil=True)
def _pair_overlaps(indptr, indices, w, n_views, stop):
    """(V, V) classes and weight that each pair of views both see (diagonal: each view's own);
    returns early once ``stop[0]`` is set."""
    counts = np.zeros((n_views, n_views), dtype=np.int64)
    weight = np.zeros((n_views, n_views), dtype=np.int64)
    for r in range(len(indptr) - 1):
        if (r & 1023) == 0 and stop[0]:
            break
        for p in range(indptr[r], indptr[r + 1]):
            a = indices[p]
            for q in range(p, indptr[r + 1]):
                b = indices[q]
                counts[a, b] += 1
                weight[a, b] += w[r]
    for a in range(n_views):
        for b in range(a + 1, n_views):
            counts[b, a] = counts[a, b]
            weight[b, a] = weight[a, b]
    return counts, weight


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


def recover(problem: Problem, views, rcc: float, remove: int, deadline: float,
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
        _, overlap = _pair_overlaps(sub.indptr.astype(np.int64), sub.indices.astype(np.int64), w, len(p.views),
                                    stop)
        q = _problem(p.views, sub, w, _own_weights(overlap), overlap, np.argsort(rank[left], kind="stable"))
        job = Search(q, remove - 1, need, deadline, stop)
        job.work()
        status, out = job.result()
        if status == FOUND:
            return sorted({int(p.views[v]) for v in rest + list(out)})
        if status == STOPPED:
            return None
    return None


@njit(cache=True, nogil=True)
def _add(v, vc_indptr, vc_indices, cv_indptr, cv_indices, w, cnt, gain, sign):
    """Add (sign 1) or remove (sign -1) view v; the change in covered weight."""
    change = 0
    for p in range(vc_indptr[v], vc_indptr[v + 1]):
        r = vc_indices[p]
        if sign > 0:
            cnt[r] += 1
            first = cnt[r] == 1
        else:
            cnt[r] -= 1
            first = cnt[r] == 0
        if first:
            change += sign * w[r]
            for q in range(cv_indptr[r], cv_indptr[r + 1]):
                gain[cv_indices[q]] -= sign * w[r]
    return change


@njit(cache=True, nogil=True, inline="always")
def _weight_of(word, base, w):
    """Sum of w over the set bits of one word whose bit 0 is class ``base``."""
    x = 0
    while word:
        x += w[base + _trailing_zeros(word)]
        word &= word - np.uint64(1)
    return x


@njit(cache=True, nogil=True, inline="always")
def _after(u, c, gain, gain0, overlap):
    """Upper bound on what u adds after the chosen views and c (see the module docstring)."""
    return gain[u] - max(0, overlap[c, u] - min(gain0[c] - gain[c], gain0[u] - gain[u]))


@njit(cache=True, nogil=True, inline="always")
def _insert_top(top, m, x):
    """Keep top[:m] the m largest values seen, in decreasing order."""
    if x > top[m - 1]:
        j = m - 1
        while j > 0 and top[j - 1] < x:
            top[j] = top[j - 1]
            j -= 1
        top[j] = x


@njit(cache=True, nogil=True, inline="always")
def _set_bits(out, rows, n):
    """Set the bits of the first n entries of ``rows`` in ``out``."""
    for t in range(n):
        out[rows[t] >> 6] |= np.uint64(1) << np.uint64(rows[t] & 63)


@njit(cache=True, nogil=True, inline="always")
def _missing_over(rest, bits_u, w, span, limit):
    """Whether the classes of ``rest`` that u does not see weigh more than ``limit``: by each
    word's set bits times its lightest class weight (most checks fail, and fail on that, so it
    is summed four words at a time without a branch), then its heaviest, then class by class
    only when those bounds leave it open."""
    n_words = len(rest)
    lo = 0
    for t0 in range(0, n_words, 4):
        for t in range(t0, min(t0 + 4, n_words)):
            lo += np.int64(_popcount(rest[t] & ~bits_u[t])) * span[0, t]
        if lo > limit:
            return True
    hi = 0
    for t in range(n_words):
        hi += np.int64(_popcount(rest[t] & ~bits_u[t])) * span[1, t]
    if hi <= limit:
        return False
    x = 0
    for t in range(n_words):
        word = rest[t] & ~bits_u[t]
        if word:
            x += _weight_of(word, t * 64, w)
            if x > limit:
                return True
    return False


@njit(cache=True, nogil=True)
def _scratch(n_views, n_words):
    """Work arrays of `_pair`."""
    u64, i64 = np.uint64, np.int64
    return (np.zeros(n_words, dtype=u64), np.zeros(n_words, dtype=u64), np.zeros(n_views, dtype=i64),
            np.zeros(2 * n_views, dtype=i64), np.zeros(n_views, dtype=np.int8))


@njit(cache=True, nogil=True, inline="always")
def _rarest_views(ub, skip, slack, cap, excluded, classes, w, cv_indptr, cv_indices, mark, out):
    """The allowed views (but ``skip``) of the classes of ``ub``, taken in the order of ``classes``
    (rarest first), until those weigh more than ``slack``, into ``out``: their number; -1 when
    all of ``ub`` fits the slack, -2 when they would be more than ``cap``."""
    n = 0
    acc = 0
    for r in classes:
        if not ub[r >> 6] & (np.uint64(1) << np.uint64(r & 63)):
            continue
        for q in range(cv_indptr[r], cv_indptr[r + 1]):
            u = cv_indices[q]
            if excluded[u] == 0 and u != skip and mark[u] == 0:
                mark[u] = 1
                out[n] = u
                n += 1
        acc += w[r]
        if acc > slack or n > cap:
            break
    for i in range(n):
        mark[out[i]] = 0
    return -2 if n > cap else (n if acc > slack else -1)


@njit(cache=True, nogil=True)
def _pair(gain, ubits, c0, need, slack, excluded, gain0, overlap, bits, w, classes, cv_indptr, cv_indices,
          span, s, pair):
    """Two more views after the chosen ones (and c0 when c0 >= 0) that add ``need``, leaving at
    most ``slack`` uncovered; ``gain`` and ``ubits`` are the gains and uncovered classes before c0.
    ``classes`` lists (at least) those uncovered classes, rarest first. Writes the two views into
    ``pair``. The search's branching rule applies: one of the two sees one of the
    rarest uncovered classes that together weigh more than the slack, so c runs over their views,
    largest bound on its gain first; its partner over the views of the rarest classes c leaves
    (over all views by their bound when those are many, as at RCC < 1), priced exactly by bit sets
    after a bound."""
    n_views, n_words = bits.shape
    ub, rest, bound, cand, mark = s
    for t in range(n_words):
        ub[t] = ubits[t] & ~bits[c0, t] if c0 >= 0 else ubits[t]
    if need <= 0:  # nothing more is needed
        pair[0], pair[1] = c0, c0
        return True
    most = 0
    for u in range(n_views):  # bounds on each allowed view's gain after c0
        bound[u] = 0
        if excluded[u] == 0:
            bound[u] = _after(u, c0, gain, gain0, overlap) if c0 >= 0 else gain[u]
            most = max(most, bound[u])
    if c0 >= 0:
        for t in range(n_words):  # what c0 takes (rest is scratch until the first views)
            rest[t] = bits[c0, t] & ubits[t]
        for u in range(n_views):
            # a view whose bound is below need - most is in no pair; for the others, what c0
            # takes of u by the shared bits of each word times its lightest weight
            if excluded[u] == 0 and bound[u] >= need - most:
                lo = 0
                for t in range(n_words):
                    lo += np.int64(_popcount(bits[u, t] & rest[t])) * span[0, t]
                bound[u] = min(bound[u], gain[u] - lo)
    # the views that may be in a pair, by bound; none when the two best bounds fall short (one
    # view may be enough alone: the only one left)
    n_by = 0
    for u in range(n_views):
        if excluded[u] == 0 and bound[u] >= need - most:
            cand[n_by] = u
            n_by += 1
    by_bound = cand[:n_by][np.argsort(-bound[cand[:n_by]], kind="mergesort")]
    if n_by == 0 or bound[by_bound[0]] + (bound[by_bound[1]] if n_by > 1 else 0) < need:
        return False
    n_c = _rarest_views(ub, -1, slack, n_views, excluded, classes, w, cv_indptr, cv_indices, mark, cand)
    top = 0  # by_bound[top:] holds every view that may be in a pair, not tried or excluded
    sub = cand[:n_c].copy()
    tried = np.int64(n_views + 1)  # a c tried is nobody's partner later; cleared on return
    found = False
    partners = cand[n_c:]
    for c in sub[np.argsort(-bound[sub], kind="mergesort")]:
        while top < n_by and excluded[by_bound[top]] != 0:
            top += 1
        p = top  # c's best possible partner: the first view after it not tried
        while p < n_by and (excluded[by_bound[p]] != 0 or by_bound[p] == c):
            p += 1
        other = bound[by_bound[p]] if p < n_by else 0
        if bound[c] + other < need:
            break  # c runs by its bound: no later one reaches the need either
        excluded[c] = tried
        g, g_lo = bound[c], gain[c]  # bounds on c's gain after c0: upper, and lower (by the heaviest weights)
        if g + other < need:
            continue
        for t in range(n_words):
            if c0 >= 0:
                g_lo -= np.int64(_popcount(bits[c, t] & bits[c0, t] & ubits[t])) * span[1, t]
            rest[t] = ub[t] & ~bits[c, t]
        # at RCC 1 the partner sees the rarest class c leaves; below, the views of the rarest classes
        # that outweigh the slack are most of them (and costly to list), so all views are scanned
        cap = n_views // 4 if slack == 0 else 0
        n_p = _rarest_views(rest, c, slack, cap, excluded, classes, w, cv_indptr, cv_indices, mark, partners)
        if n_p == -1:  # c alone is enough
            pair[0], pair[1] = c, c
            found = True
            break
        for j in range(n_by if n_p == -2 else n_p):
            u = by_bound[j] if n_p == -2 else partners[j]
            if n_p == -2 and bound[u] < need - g:
                break  # by their bound, no later view adds enough
            if excluded[u] != 0:
                continue
            # as `_after`, with u's gain after c0 bounded by bound[u] (the bound grows with it)
            after = bound[u] - max(0, overlap[c, u] - min(gain0[c] - g_lo, gain0[u] - bound[u]))
            if after >= need - g and not _missing_over(rest, bits[u], w, span, slack):
                pair[0], pair[1] = c, u
                found = True
                break
        if found:
            break
    for c in sub:
        if excluded[c] == tried:
            excluded[c] = 0
    return found


@njit(cache=True, nogil=True, inline="always")
def _list_uncovered(classes, cnt, out):
    """The classes of ``classes`` that no chosen view sees, in that order, into ``out``: their number."""
    n = 0
    for r in classes:
        if cnt[r] == 0:
            out[n] = r
            n += 1
    return n


@njit(cache=True, nogil=True, inline="always")
def _top_views(price, excluded, m, top_v, top_p):
    """The m allowed views of highest price into top_v (prices into top_p), in decreasing order;
    -1 and 0 past the allowed views."""
    top_v[:m] = -1
    top_p[:m] = 0.0
    for u in range(len(price)):
        x = price[u]
        if excluded[u] != 0 or x <= top_p[m - 1]:
            continue
        j = m - 1
        while j > 0 and top_p[j - 1] < x:
            top_p[j], top_v[j] = top_p[j - 1], top_v[j - 1]
            j -= 1
        top_p[j], top_v[j] = x, u


@njit(cache=True, nogil=True)
def _lagrange(theta, uncovered, n_unc, wf, excluded, m, iters, target, vc_indptr, vc_indices, cv_indptr,
              cv_indices, price, best_price, best_theta, hits, direction, top_v, top_p):
    """An upper bound on the weight that m allowed views add to the chosen ones (a share of the
    total), by the LP relaxation's Lagrangian dual: for any class prices p_r = w_r theta_r with
    theta in [0, 1], m views add at most sum_r (w_r - p_r) + the m highest view prices
    sum_{r in v} p_r (over uncovered r). Projected subgradient steps on theta (Polyak's, towards
    ``target``), from theta as given, which it leaves at the last iterate; stops once below target.
    Returns (bound, its sum_r (w_r - p_r)), with the best iterate's view prices in ``best_price``
    and its theta in ``best_theta`` (over the uncovered classes)."""
    best, best_base = np.inf, 0.0
    price[:] = 0.0
    base = 0.0
    for t in range(n_unc):
        r = uncovered[t]
        pr = wf[r] * theta[r]
        base += wf[r] - pr
        if pr > 0.0:
            for q in range(cv_indptr[r], cv_indptr[r + 1]):
                price[cv_indices[q]] += pr
    for it in range(iters):
        _top_views(price, excluded, m, top_v, top_p)
        f = base + top_p[:m].sum()
        if f < best:
            best, best_base = f, base
            best_price[:] = price
            for t in range(n_unc):
                best_theta[uncovered[t]] = theta[uncovered[t]]
        if best < target or it == iters - 1:
            break
        for j in range(m):  # the subgradient: w_r (views of the top m seeing r - 1)
            v = top_v[j]
            if v >= 0:
                for q in range(vc_indptr[v], vc_indptr[v + 1]):
                    hits[vc_indices[q]] += 1
        norm = 0.0
        for t in range(n_unc):
            r = uncovered[t]
            g = (1.0 - LAG_BETA) * (hits[r] - 1) + LAG_BETA * direction[r] if it > 0 else hits[r] - 1.0
            direction[r] = g
            if (g > 0 and theta[r] > 0.0) or (g < 0 and theta[r] < 1.0):
                norm += wf[r] * g * g
        step = (f - target) / norm if norm > 0.0 else 0.0
        for t in range(n_unc):  # prices move only with the classes whose theta does
            r = uncovered[t]
            g = direction[r]
            if g == 0:
                continue
            x = min(1.0, max(0.0, theta[r] - step * g))
            if x != theta[r]:
                delta = wf[r] * (x - theta[r])
                theta[r] = x
                base -= delta
                for q in range(cv_indptr[r], cv_indptr[r + 1]):
                    price[cv_indices[q]] += delta
        for j in range(m):
            v = top_v[j]
            if v >= 0:
                for q in range(vc_indptr[v], vc_indptr[v + 1]):
                    hits[vc_indices[q]] = 0
        if norm == 0.0:
            break
    return best, best_base


@njit(cache=True, nogil=True)
def _child_bound(c, m, base, node_price, theta, wf, cnt, excluded, vc_indptr, vc_indices, cv_indptr, cv_indices,
                 price, top_v, top_p):
    """`_lagrange`'s bound for the child that adds c to a node with m views to go, by the node's
    prices: what c adds, the node's sum_r (w_r - p_r) less c's classes', and the m - 1 highest
    view prices over the classes c leaves (c's own is then 0)."""
    price[:] = node_price
    b = base
    for q in range(vc_indptr[c], vc_indptr[c + 1]):
        r = vc_indices[q]
        if cnt[r] == 0:
            pr = wf[r] * theta[r]
            b += pr
            for j in range(cv_indptr[r], cv_indptr[r + 1]):
                price[cv_indices[j]] -= pr
    _top_views(price, excluded, m - 1, top_v, top_p)
    return b + top_p[:m - 1].sum()


@njit(cache=True, nogil=True, inline="always")
def _branch_views(classes, n_classes, acc, slack, cap, allowed, excluded, w, cv_indptr, cv_indices, listed, out):
    """The allowed views of ``classes[:n_classes]`` in order (classes with none are skipped), into
    ``out``, until ``acc`` plus the classes' weight passes ``slack`` or ``cap`` views are listed:
    (views listed, that weight). ``listed`` is (V,) scratch."""
    listed[:] = False
    n = 0
    for t in range(n_classes):
        r = classes[t]
        if allowed[r] == 0:
            continue
        for q in range(cv_indptr[r], cv_indptr[r + 1]):
            u = cv_indices[q]
            if excluded[u] == 0 and not listed[u]:
                listed[u] = True
                out[n] = u
                n += 1
        acc += w[r]
        if acc > slack or n >= cap:
            break
    return n, acc


@njit(cache=True, nogil=True)
def _search(k, thr, total, vc_indptr, vc_indices, cv_indptr, cv_indices, w, gain0, overlap, bits, merged, by_ratio,
            span, stop, late, claims, me, unit_depth, lag_steps, lag_resteps, out):
    n_views, n_rows, n_words = len(gain0), len(w), bits.shape[1]
    slack = total - thr
    excluded = np.zeros(n_views, dtype=np.int64)  # depth + 1 of the node that excluded the view; 0: allowed
    ubits = np.zeros(n_words, dtype=np.uint64)
    _set_bits(ubits, np.arange(n_rows), n_rows)
    pair = np.zeros(2, dtype=np.int64)
    scratch = _scratch(n_views, n_words)
    if k == 1:
        best = np.argmax(gain0)
        if gain0[best] >= thr:
            out[0] = best
            return FOUND
        return NONE
    if k == 2:
        by_degree = merged[np.argsort((cv_indptr[1:] - cv_indptr[:-1])[merged], kind="mergesort")]
        if _pair(gain0, ubits, -1, thr, slack, excluded, gain0, overlap, bits, w, by_degree, cv_indptr, cv_indices,
                 span, scratch, pair):
            out[:] = pair
            return FOUND
        return NONE
    # nodes with three or more views to go; their children with two to go are priced by _pair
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
            n_unc = _list_uncovered(merged, cnt, uncovered)
            if m == 3:
                ubits[:] = 0
                _set_bits(ubits, uncovered, n_unc)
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
                    _insert_top(top, m, w[r])
                    if lost + packed - top[:m].sum() > slack:
                        lost = slack + 1
                        break
            if lost <= slack:
                # Q: the rarest classes until leaving all of them uncovered breaks the slack
                n, acc = _branch_views(by_allowed, n_unc, lost, slack, n_views + 1, allowed, excluded, w, cv_indptr,
                                       cv_indices, listed, order[d])
                if acc <= slack:  # everything reachable fits the slack: k - 1 views would do
                    n = 0
                elif slack > 0:  # the same rule over classes taken by weight per view: keep the fewer views
                    n_w = _list_uncovered(by_ratio, cnt, by_weight)
                    n_alt, acc = _branch_views(by_weight, n_w, lost, slack, n, allowed, excluded, w, cv_indptr,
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
                    f, base = _lagrange(theta, uncovered, n_unc, wf, excluded, m, lag_steps[m], need_f - LAG_AIM,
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
            _add(c, vc_indptr, vc_indices, cv_indptr, cv_indices, w, cnt, gain, -1)
            excluded[c] = d + 1
            chosen[d] = -1
            due = True
        m = k - d
        nxt = -1
        while pos[d] < n_cand[d]:
            if due and m < n_lag and lag_on[m] and lag_resteps > 0:
                # the child tried last now excluded: better prices may close the node
                n_unc = _list_uncovered(merged, cnt, uncovered)
                if d < unit_depth:
                    # above the units, every worker must walk the same tree whichever units it
                    # searched: the node's bounds go on from its own iterate, not the subtrees'
                    for t in range(n_unc):
                        r = uncovered[t]
                        theta_aside[r] = theta[r]
                        theta[r] = lag_iter[m, r]
                need_f = (thr - cov[d]) / total
                f, base = _lagrange(theta, uncovered, n_unc, wf, excluded, m, lag_resteps, need_f - LAG_AIM,
                                    vc_indptr, vc_indices, cv_indptr, cv_indices, price, lag_new, lag_new_theta, hits,
                                    direction, top_v, top_p)
                _top_views(lag_p[m], excluded, m, top_v, top_p)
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
                _insert_top(top, m - 1, _after(u, c, gain, gain0, overlap))
            if cov[d] + gain[c] + top[:m - 1].sum() < thr:
                excluded[c] = d + 1
                continue
            if m < n_lag and lag_on[m]:  # the node's prices bound the child's
                if m == 3:  # by the views' prices over the node's classes (c's pairs cost little more)
                    _top_views(lag_p[m], excluded, m, top_v, top_p)
                    b = lag_base[m] + lag_p[m, c] + top_p[:m - 1].sum()
                    for j in range(m):
                        if top_v[j] == c:
                            b = lag_base[m] + top_p[:m].sum()
                else:
                    b = _child_bound(c, m, lag_base[m], lag_p[m], lag_theta[m], wf, cnt, excluded, vc_indptr,
                                     vc_indices, cv_indptr, cv_indices, price, top_v, top_p)
                if b < (thr - cov[d]) / total - LAG_EPS:
                    excluded[c] = d + 1
                    continue
            if m == 3:  # the child has two views to go: price its pairs without updating the state
                if stop[0] != 0 or late[0] != 0:
                    return STOPPED
                excluded[c] = d + 1  # neither its own partner nor one of the later siblings'
                if _pair(gain, ubits, c, thr - cov[d] - gain[c], slack, excluded, gain0, overlap, bits, w, rarest,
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
            cov[d + 1] = cov[d] + _add(nxt, vc_indptr, vc_indices, cv_indptr, cv_indices, w, cnt, gain, 1)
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
