"""The branch and bound's problem: face classes with integer weights, the views that see them, their
pairwise overlaps, and the dominated views and classes dropped before a search."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from numba import njit

from ...coverage import Instance
from ..record import RCC_TOLERANCE
from ..reductions import merge_identical
from .order import ratio_order

#: Steps of `pair_overlaps` (a class seen by d views costs d^2) per second, measured at about 1e9.
PAIR_STEPS_PER_S = 1e9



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
    by_ratio: np.ndarray  # (R,) classes in the order of :func:`ratio_order`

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
    rows = instance.coverable_views()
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
    return make_problem(views, rows, w, gain0, overlap, merged)



def make_problem(views, rows: sp.csr_matrix, w, gain0, overlap, merged) -> Problem:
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
                   ratio_order(vc_indptr, vc_indices, cv_indptr, cv_indices, w.astype(np.float64), n_views))



def _drop_dominated(rows: sp.csr_matrix, w: np.ndarray, views: np.ndarray, stop: np.ndarray):
    """Drop views whose classes another view also sees (the lower index kept among equals), merge the
    classes that differed only in them; the kept views' pairwise overlaps w(a ∩ b) and each one's
    own weight (the overlaps' diagonal, which is then zeroed)."""
    rows.sort_indices()
    indptr, indices = rows.indptr.astype(np.int64), rows.indices.astype(np.int64)
    counts, overlap = pair_overlaps(indptr, indices, w, rows.shape[1], stop)
    if stop[0]:
        return None
    size = np.diag(counts).copy()
    idx = np.arange(len(size))
    inside = (counts == size[:, None]) & (idx[:, None] != idx[None, :])  # [a, b]: a ⊆ b
    smaller = (size[:, None] < size[None, :]) | ((size[:, None] == size[None, :]) & (idx[:, None] > idx[None, :]))
    keep = ~((inside & smaller).any(axis=1) | (size == 0))
    own = own_weights(overlap)
    if keep.all():
        return rows, w, views, overlap, own
    # a kept view sees all or none of the classes merged here, so its own weight is unchanged
    rows, merged, _ = merge_identical(rows[:, keep], w.astype(np.float64))
    return rows, np.rint(merged).astype(np.int64), views[keep], overlap[np.ix_(keep, keep)], own[keep]



def own_weights(overlap: np.ndarray) -> np.ndarray:
    """Each view's own weight: the overlaps' diagonal, which is then zeroed in place."""
    own = np.diag(overlap).copy()
    np.fill_diagonal(overlap, 0)
    return own



@njit(cache=True, nogil=True)
def pair_overlaps(indptr, indices, w, n_views, stop):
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
