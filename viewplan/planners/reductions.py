"""Reductions of a view-planning instance before a search: the rows, weights and views that a
minimum cover needs, and what it covers for certain.

Faces seen by the same set of views are merged into one row; for set cover, a row whose view set
strictly contains another row's is dropped (implied); a view whose rows are a subset of another
view's is dropped (dominated, the lower index kept on ties). For partial cover, a class heavier than
the area the RCC may leave uncovered must be covered: it becomes a set-cover row, and a class whose
views include all of a forced class's is covered with it, so it leaves the model and its area counts
as covered. Used by the MILP (:mod:`.exact`) and the branch and bound (:mod:`.branch`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..coverage import Instance


@dataclass
class Reduced:
    """Face classes x views after the reductions."""

    rows: sp.csr_matrix  # (R, V') bool: which kept views see each face class
    weights: np.ndarray  # (R,) area of each face class
    views: np.ndarray  # (V',) original indices of the kept views
    stats: dict
    forced: np.ndarray | None = None  # (R,) bool: classes every plan covers (partial cover only)
    covered_weight: float = 0.0  # area of the classes dropped as covered with a forced one

    @property
    def total_weight(self) -> float:
        """A(U): the area of every class, those dropped as covered included."""
        return float(self.weights.sum()) + self.covered_weight


def reduce(instance: Instance, rcc: float, deadline: float | None = None, k: int = 1) -> Reduced:
    """Merge identical rows, drop implied rows and dominated views; past ``deadline``
    (``time.perf_counter()``) the dominance rounds stop (what they found stays valid). Below RCC 1
    the rows implied are those covered with a forced class (see the module docstring).
    With ``k`` > 1 views per face view dominance does not hold (a dominated view may be needed to
    reach k), and a row is implied only by a row whose views it contains and needs as many of."""
    mesh = instance.mesh
    full_cover = rcc >= 1.0
    faces = np.flatnonzero(instance.coverable)
    cols = instance.coverable_views()
    stats = {"faces": len(faces), "views": instance.n_views}
    rows, weights, inverse = merge_identical(cols, mesh.face_areas[faces])
    stats["distinct_rows"] = rows.shape[0]
    if not full_cover:
        return _reduce_partial(rows, weights, rcc, k, deadline, stats)
    if k == 1:  # neighbouring faces have nearly equal view sets: cheap implied rows first
        keep = ~_neighbour_implied(instance, faces, inverse, rows)
        rows, weights = rows[keep], weights[keep]
        stats["rows_after_neighbours"] = rows.shape[0]
    views = np.arange(instance.n_views)
    for _ in range(3 if k == 1 else 0):  # each reduction can enable the other; a few rounds reach a fixed point
        if deadline is not None and time.perf_counter() > deadline:
            stats["dominance"] = "stopped at the time limit"
            break
        before = (rows.shape[0], len(views))
        if rows.shape[0]:
            keep = ~_dominated_rows(rows, deadline)
            rows, weights = rows[keep], weights[keep]
        keep_v = ~_dominated_views(rows.T.tocsr(), deadline)
        rows, views = rows[:, keep_v].tocsr(), views[keep_v]
        if not keep_v.all():  # rows that differed only in dropped views are one class now
            rows, weights, _ = merge_identical(rows, weights)
        if (rows.shape[0], len(views)) == before:
            break
    stats.update(rows=rows.shape[0], kept_views=len(views))
    return Reduced(rows, weights, views, stats)


def _reduce_partial(rows: sp.csr_matrix, weights: np.ndarray, rcc: float, k: int, deadline: float | None,
                    stats: dict) -> Reduced:
    """Partial cover: force the classes heavier than the slack, drop the classes covered with a
    forced one, then dominated views (k = 1), in rounds: a dropped view merges classes, which
    can make them heavy."""
    total = float(weights.sum())
    slack = total - required_weight(rcc, total)  # leaving more than this uncovered misses the target
    views, covered, n_implied = np.arange(rows.shape[1]), 0.0, 0
    for _ in range(3):
        if deadline is not None and time.perf_counter() > deadline:
            stats["dominance"] = "stopped at the time limit"
            break
        before = (rows.shape[0], len(views))
        forced = weights > slack
        implied = _implied_by_forced(rows, forced, np.minimum(k, np.diff(rows.indptr)), deadline)
        covered += float(weights[implied].sum())
        n_implied += int(implied.sum())
        rows, weights = rows[~implied], weights[~implied]
        if k == 1:
            keep_v = ~_dominated_views(rows.T.tocsr(), deadline)
            rows, views = rows[:, keep_v].tocsr(), views[keep_v]
            if not keep_v.all():
                rows, weights, _ = merge_identical(rows, weights)
        if (rows.shape[0], len(views)) == before:
            break
    forced = weights > slack
    stats.update(rows=rows.shape[0], kept_views=len(views), forced_rows=int(forced.sum()),
                 rows_covered_with_forced=n_implied)
    return Reduced(rows, weights, views, stats, forced, covered)


def required_weight(rcc: float, total: float) -> float:
    """The area a plan must cover, as the float test checks it (a relative hair below rcc x total)."""
    return rcc * total * (1 - 1e-9)


def _implied_by_forced(rows: sp.csr_matrix, forced: np.ndarray, need: np.ndarray, deadline: float | None) -> np.ndarray:
    """(R,) rows whose views include all of a forced row's (another one), needing no more of them:
    covered whenever that row is."""
    out = np.zeros(rows.shape[0], dtype=bool)
    for small, big in _subset_pairs(rows, chunk=256, deadline=deadline, among=np.flatnonzero(forced)):
        out[big[need[big] <= need[small]]] = True
    return out


def merge_identical(rows: sp.csr_matrix, weights: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
    """One row per distinct view set, weighted by the sum of its members; and each input row's class."""
    rows = rows.tocsr()
    rows.sort_indices()
    keys = [rows.indices[rows.indptr[i]:rows.indptr[i + 1]].tobytes() for i in range(rows.shape[0])]
    _, first, inverse = np.unique(np.array(keys, dtype=object), return_index=True, return_inverse=True)
    return rows[first], np.bincount(inverse, weights, minlength=len(first)), inverse


def _neighbour_implied(instance: Instance, faces: np.ndarray, inverse: np.ndarray, rows: sp.csr_matrix) -> np.ndarray:
    """(R,) rows whose view set strictly contains the set of a face next to one of their faces
    (sharing an edge): implied at RCC 1, found in one pass over the mesh's edges."""
    from .._kernels import strict_supersets

    pos = np.full(instance.mesh.n_faces, -1, dtype=np.int64)
    pos[faces] = inverse
    ef_indptr, ef_faces = instance.edge_faces
    return strict_supersets(ef_indptr, ef_faces, pos, rows.indptr.astype(np.int64), rows.indices.astype(np.int64))


def _subset_pairs(sets: sp.csr_matrix, chunk: int = 1024, deadline: float | None = None,
                  among: np.ndarray | None = None):
    """Yield (i, j) index arrays with set i ⊆ set j, i != j, i non-empty (rows of a bool matrix; i
    from ``among``, all rows by default); stops early past ``deadline`` (the pairs found are still
    right, some are missed)."""
    a = sets.astype(np.float32)
    size = np.diff(sets.indptr)
    at = a.T.tocsc()
    among = np.arange(a.shape[0]) if among is None else among
    for start in range(0, len(among), chunk):
        if deadline is not None and time.perf_counter() > deadline:
            return
        i = among[start:start + chunk]
        inter = (a[i] @ at).tocoo()  # elements each set i shares with each set j
        hit = (inter.data >= size[i][inter.row] - 0.5) & (i[inter.row] != inter.col)
        yield i[inter.row[hit]], inter.col[hit]


def _dominated_rows(rows: sp.csr_matrix, deadline: float | None = None, chunk: int = 4096) -> np.ndarray:
    """Rows whose view set strictly contains another row's (their constraint is implied at RCC 1).

    Rows are visited by size and checked, as bit sets, against the minimal rows found so far that
    hold their rarest view; past ``deadline`` the rest are kept (what was found stays right)."""
    from .._kernels import nonminimal_rows, row_bits

    indptr, indices = rows.indptr.astype(np.int64), rows.indices.astype(np.int64)
    n_rows, n_cols = rows.shape
    size = np.diff(indptr)
    if n_rows == 0 or size.min() == 0:
        raise ValueError("every row needs a view")
    # each row is filed under its rarest view, which keeps the lists short
    freq = np.bincount(indices, minlength=n_cols)
    key = np.minimum.reduceat(freq[indices] * n_cols + indices, indptr[:-1]) % n_cols
    order = np.argsort(size, kind="stable")
    bits = row_bits(indptr, indices, n_cols)
    head, nxt = np.full(n_cols, -1, dtype=np.int64), np.full(n_rows, -1, dtype=np.int64)
    out = np.zeros(n_rows, dtype=bool)
    for start in range(0, n_rows, chunk):
        if deadline is not None and time.perf_counter() > deadline:
            break
        nonminimal_rows(indptr, indices, bits, order, key, start, min(start + chunk, n_rows), head, nxt, out)
    return out


def _dominated_views(cols: sp.csr_matrix, deadline: float | None = None) -> np.ndarray:
    """Views whose row set is contained in another kept view's; empty views too."""
    size = np.diff(cols.indptr)
    out = size == 0
    for small, big in _subset_pairs(cols, deadline=deadline):
        drop = (size[small] < size[big]) | ((size[small] == size[big]) & (small > big))
        out[small[drop]] = True
    return out
