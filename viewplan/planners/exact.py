"""Exact minimum number of views as an integer program (HiGHS), with reductions and bounds.

RCC = 1 is set cover over the coverable faces; RCC < 1 is area-weighted partial cover
(``y_r <= sum x_v`` per face class, ``sum a_r y_r >= rcc * A(U)``). Before solving, faces
seen by the same set of views are merged into one row; for set cover, a row whose view set
strictly contains another row's is dropped (implied); a view whose rows are a subset of
another view's is dropped (dominated, the lower index kept on ties). The solver is
warm-started with the best heuristic plan and stopped at a time limit; the proven lower
bound is always reported beside the best plan.
"""

from __future__ import annotations

import time
from collections.abc import Callable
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


def reduce(instance: Instance, full_cover: bool, deadline: float | None = None, k: int = 1) -> Reduced:
    """Merge identical rows, drop implied rows (set cover only) and dominated views; past
    ``deadline`` (``time.perf_counter()``) the dominance rounds stop (what they found stays valid).
    With ``k`` > 1 views per face neither dominance holds (a dominated view may be needed to reach k),
    so only identical rows merge."""
    mesh = instance.mesh
    faces = np.flatnonzero(instance.coverable)
    cols = instance.seen_csc[:, faces].T.tocsr()  # (F_U, V) views seeing each face
    cols.sort_indices()
    stats = {"faces": len(faces), "views": instance.n_views}
    rows, weights, inverse = _merge_identical(cols, mesh.face_areas[faces])
    stats["distinct_rows"] = rows.shape[0]
    if full_cover and k == 1:  # neighbouring faces have nearly equal view sets: cheap implied rows first
        keep = ~_neighbour_implied(instance, faces, inverse, rows)
        rows, weights = rows[keep], weights[keep]
        stats["rows_after_neighbours"] = rows.shape[0]
    views = np.arange(instance.n_views)
    for _ in range(3 if k == 1 else 0):  # each reduction can enable the other; a few rounds reach a fixed point
        if deadline is not None and time.perf_counter() > deadline:
            stats["dominance"] = "stopped at the time limit"
            break
        before = (rows.shape[0], len(views))
        if full_cover and rows.shape[0]:
            keep = ~_dominated_rows(rows, deadline)
            rows, weights = rows[keep], weights[keep]
        keep_v = ~_dominated_views(rows.T.tocsr(), deadline)
        rows, views = rows[:, keep_v].tocsr(), views[keep_v]
        if not keep_v.all():  # rows that differed only in dropped views are one class now
            rows, weights, _ = _merge_identical(rows, weights)
        if (rows.shape[0], len(views)) == before:
            break
    stats.update(rows=rows.shape[0], kept_views=len(views))
    return Reduced(rows, weights, views, stats)


def _merge_identical(rows: sp.csr_matrix, weights: np.ndarray) -> tuple[sp.csr_matrix, np.ndarray, np.ndarray]:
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


def _subset_pairs(sets: sp.csr_matrix, chunk: int = 1024, deadline: float | None = None):
    """Yield (i, j) index arrays with set i ⊆ set j, i != j (rows of a bool matrix); stops early
    past ``deadline`` (the pairs found are still right, some are missed)."""
    a = sets.astype(np.float32)
    size = np.diff(sets.indptr)
    at = a.T.tocsc()
    for start in range(0, a.shape[0], chunk):
        if deadline is not None and time.perf_counter() > deadline:
            return
        inter = (a[start:start + chunk] @ at).toarray()
        i, j = np.nonzero(inter >= size[start:start + chunk, None] - 0.5)
        i = i + start
        keep = i != j
        yield i[keep], j[keep]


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


@dataclass
class ExactResult:
    views: list[int]
    optimal: bool
    lower_bound: int
    lp_bound: float
    stats: dict


def solve(instance: Instance, rcc: float, time_limit: float = 60.0, warm_start: list[int] | None = None,
          threads: int | None = None, deadline: float | None = None, k: int = 1,
          stop: Callable[[], bool] | None = None) -> ExactResult:
    """Minimum views reaching the RCC; the best plan found, its proven lower bound, the LP bound.

    The reductions and the solver together keep ``time_limit`` (or ``deadline``, a
    ``time.perf_counter()`` value, when given). ``k``: views each face needs (capped at the views
    that see it, :func:`viewplan.coverage.requirement`). ``stop``: the solver is interrupted as soon
    as it returns true (another search proved the optimum)."""
    import highspy

    deadline = deadline if deadline is not None else time.perf_counter() + time_limit
    full = rcc >= 1.0
    red = reduce(instance, full, deadline=time.perf_counter() + 0.3 * max(0.0, deadline - time.perf_counter()), k=k)
    r, v = red.rows.shape
    need = np.minimum(k, np.diff(red.rows.indptr)).astype(np.float64)  # per face class
    target = rcc * float(red.weights.sum())

    h = _quiet_highs(highspy)
    h.setOptionValue("time_limit", max(0.05, deadline - time.perf_counter()))

    def stop_at_deadline(event):  # HiGHS's own time limit is checked too coarsely in some phases
        if time.perf_counter() > deadline or (stop is not None and stop()):
            event.interrupt()

    h.cbSimplexInterrupt += stop_at_deadline
    h.cbMipInterrupt += stop_at_deadline
    h.setOptionValue("mip_rel_gap", 0.0)
    if threads:
        h.setOptionValue("threads", int(threads))
    lp = highspy.HighsLp()
    inf = highspy.kHighsInf
    if full:
        ncol, a = v, red.rows.astype(np.float64).tocsr()
        row_lower, row_upper = need, np.full(r, inf)
        cost, upper = np.ones(v), np.ones(v)
    else:
        # columns: x (v views) then y (r face classes); rows: need_r y_r - sum x <= 0, then sum a y >= target
        ncol = v + r
        cover = sp.hstack([-red.rows.astype(np.float64), sp.diags(need, format="csr")]).tocsr()
        area_row = sp.csr_matrix(np.concatenate([np.zeros(v), red.weights])[None, :])
        a = sp.vstack([cover, area_row]).tocsr()
        row_lower = np.concatenate([np.full(r, -inf), [target * (1 - 1e-9)]])
        row_upper = np.concatenate([np.zeros(r), [inf]])
        cost, upper = np.concatenate([np.ones(v), np.zeros(r)]), np.ones(ncol)
    lp.num_col_, lp.num_row_ = ncol, a.shape[0]
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = cost, np.zeros(ncol), upper
    lp.row_lower_, lp.row_upper_ = row_lower, row_upper
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = a.indptr, a.indices, a.data
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = ncol, a.shape[0]
    h.passModel(lp)
    h.run()
    lp_bound = float(h.getInfo().objective_function_value)

    # y_r may stay continuous for one view per face (y_r <= sum x, an integer); not for k, where
    # y_r = 1/k would credit a face seen once
    n_int = v if (full or k == 1) else ncol
    h.changeColsIntegrality(n_int, np.arange(n_int, dtype=np.int32), np.full(n_int, highspy.HighsVarType.kInteger))
    h.setOptionValue("time_limit", max(0.05, deadline - time.perf_counter()))  # the LP took its share
    position = {int(view): k for k, view in enumerate(red.views)}
    if warm_start:
        x0 = np.zeros(ncol)
        for view in _remap_warm_start(instance, red, warm_start, position):
            x0[position[view]] = 1.0
        if not full:
            x0[v:] = (red.rows.astype(np.float64) @ x0[:v] >= need).astype(float)
        sol = highspy.HighsSolution()
        sol.col_value = x0
        sol.value_valid = True
        h.setSolution(sol)
    h.run()
    info = h.getInfo()
    status = h.getModelStatus()
    x = np.asarray(h.getSolution().col_value[:v])
    views = sorted(int(red.views[k]) for k in np.flatnonzero(x > 0.5))
    bound = int(np.ceil(max(info.mip_dual_bound, lp_bound) - 1e-6))
    optimal = status == highspy.HighsModelStatus.kOptimal or (views and bound >= len(views))
    if optimal:
        bound = len(views)
    return ExactResult(views, bool(optimal), bound, lp_bound, red.stats)


def _quiet_highs(highspy):
    """A silent solver; its licence banner goes to stderr so stdout stays clean for --json."""
    import os
    import sys

    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        h = highspy.Highs()
        h.silent()
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)
    return h


def _remap_warm_start(instance: Instance, red: Reduced, plan: list[int], position: dict) -> list[int]:
    """Replace dropped (dominated) views of a heuristic plan by a kept view that covers their rows."""
    out = []
    seen_cols = red.rows.T.tocsr()
    for view in plan:
        if view in position:
            out.append(view)
            continue
        faces = instance.seen[view]
        best, best_cover = None, -1
        for k, kept in enumerate(red.views):
            c = faces.multiply(instance.seen[int(kept)]).nnz
            if c > best_cover and seen_cols[k].nnz:
                best, best_cover = int(kept), c
        if best is not None:
            out.append(best)
    return out
