"""Exact minimum number of views as an integer program (HiGHS), with reductions and bounds.

RCC = 1 is set cover over the coverable faces; RCC < 1 is area-weighted partial cover
(``y_r <= sum x_v`` per face class, ``sum a_r y_r >= rcc * A(U)``). Before solving, faces
seen by the same set of views are merged into one row; for set cover, a row whose view set
strictly contains another row's is dropped (implied); a view whose rows are a subset of
another view's is dropped (dominated, the lower index kept on ties). For partial cover, a class
heavier than the area the RCC may leave uncovered must be covered: it becomes a set-cover row
(``sum x >= 1``, no y), and a class whose views include all of a forced class's is covered with
it, so it leaves the model and its area counts as covered. The solver is
warm-started with the best heuristic plan and stopped at a time limit; the proven lower
bound is always reported beside the best plan.
"""

from __future__ import annotations

import threading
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
    cols = instance.seen_csc[:, faces].T.tocsr()  # (F_U, V) views seeing each face
    cols.sort_indices()
    stats = {"faces": len(faces), "views": instance.n_views}
    rows, weights, inverse = _merge_identical(cols, mesh.face_areas[faces])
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
            rows, weights, _ = _merge_identical(rows, weights)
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
    slack = total - _target(rcc, total)  # leaving more than this uncovered misses the target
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
                rows, weights, _ = _merge_identical(rows, weights)
        if (rows.shape[0], len(views)) == before:
            break
    forced = weights > slack
    stats.update(rows=rows.shape[0], kept_views=len(views), forced_rows=int(forced.sum()),
                 rows_covered_with_forced=n_implied)
    return Reduced(rows, weights, views, stats, forced, covered)


def _target(rcc: float, total: float) -> float:
    """The area a plan must cover, as the float test checks it (a relative hair below rcc x total)."""
    return rcc * total * (1 - 1e-9)


def _implied_by_forced(rows: sp.csr_matrix, forced: np.ndarray, need: np.ndarray, deadline: float | None) -> np.ndarray:
    """(R,) rows whose views include all of a forced row's (another one), needing no more of them:
    covered whenever that row is."""
    out = np.zeros(rows.shape[0], dtype=bool)
    for small, big in _subset_pairs(rows, chunk=256, deadline=deadline, among=np.flatnonzero(forced)):
        out[big[need[big] <= need[small]]] = True
    return out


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


@dataclass
class ExactResult:
    views: list[int]
    optimal: bool
    lower_bound: int
    lp_bound: float
    stats: dict


def solve(instance: Instance, rcc: float, time_limit: float, warm_start: list[int] | None = None,
          threads: int | None = None, deadline: float | None = None, k: int = 1,
          stop: Callable[[], bool] | None = None, lp_only: bool = False) -> ExactResult:
    """Minimum views reaching the RCC; the best plan found, its proven lower bound, the LP bound.

    The reductions and the solver together keep ``time_limit`` (or ``deadline``, a
    ``time.perf_counter()`` value, when given). ``k``: views each face needs (capped at the views
    that see it, :func:`viewplan.coverage.requirement`). ``stop``: the solver is interrupted as soon
    as it returns true (another search proved the optimum). ``lp_only``: return after the LP
    relaxation, with its bound and no plan."""
    import highspy

    deadline = deadline if deadline is not None else time.perf_counter() + time_limit
    red = reduce(instance, rcc, deadline=time.perf_counter() + 0.3 * max(0.0, deadline - time.perf_counter()), k=k)
    need = np.minimum(k, np.diff(red.rows.indptr)).astype(np.float64)  # per face class
    forced = np.ones(red.rows.shape[0], dtype=bool) if red.forced is None else red.forced
    # what the free classes (the y columns) must add to the forced and the covered ones
    target = _target(rcc, red.total_weight) - red.covered_weight - float(red.weights[forced].sum())
    full = rcc >= 1.0 or target <= 0
    light = np.flatnonzero(~forced)
    r, v = len(light), red.rows.shape[1]

    h = _quiet_highs(highspy)
    h.setOptionValue("time_limit", max(0.05, deadline - time.perf_counter()))

    def stop_at_deadline(event):  # HiGHS's own time limit is checked too coarsely in some phases
        if time.perf_counter() > deadline or (stop is not None and stop()):
            event.interrupt()

    h.cbSimplexInterrupt += stop_at_deadline
    h.cbMipInterrupt += stop_at_deadline
    h.setOptionValue("mip_rel_gap", 0.0)
    if k > 1:  # handed a warm start, its presolve has cut off the optimum here (HiGHS 1.16; a test)
        h.setOptionValue("presolve", "off")
    if threads:
        h.setOptionValue("threads", int(threads))
    lp = highspy.HighsLp()
    inf = highspy.kHighsInf
    if full:
        ncol, a = v, red.rows[forced].astype(np.float64).tocsr()
        row_lower, row_upper = need[forced], np.full(a.shape[0], inf)
        cost, upper = np.ones(v), np.ones(v)
    else:
        # columns: x (v views) then y (r free classes); rows: sum x >= need_h per forced class h,
        # need_r y_r - sum x <= 0 per free class r, then sum a y >= target
        ncol = v + r
        n_forced = int(forced.sum())
        hard = sp.hstack([red.rows[forced].astype(np.float64), sp.csr_matrix((n_forced, r))])
        cover = sp.hstack([-red.rows[light].astype(np.float64), sp.diags(need[light], format="csr")])
        area_row = sp.csr_matrix(np.concatenate([np.zeros(v), red.weights[light]])[None, :])
        a = sp.vstack([hard, cover, area_row]).tocsr()
        row_lower = np.concatenate([need[forced], np.full(r, -inf), [target]])
        row_upper = np.concatenate([np.full(n_forced, inf), np.zeros(r), [inf]])
        cost, upper = np.concatenate([np.ones(v), np.zeros(r)]), np.ones(ncol)
    lp.num_col_, lp.num_row_ = ncol, a.shape[0]
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = cost, np.zeros(ncol), upper
    lp.row_lower_, lp.row_upper_ = row_lower, row_upper
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = a.indptr, a.indices, a.data
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = ncol, a.shape[0]
    h.passModel(lp)
    t_lp = time.perf_counter()
    h.run()
    t_lp = time.perf_counter() - t_lp
    solved = h.getModelStatus() == highspy.HighsModelStatus.kOptimal
    lp_bound = float(h.getInfo().objective_function_value) if solved else _dual_bound(h, lp, a)
    if lp_only or deadline - time.perf_counter() < t_lp:
        # the MIP solves that LP again at its root, where HiGHS heeds neither its time limit nor the
        # interrupt (docs/planning.md): the LP's bound is the answer
        return ExactResult([], False, max(1, int(np.ceil(lp_bound - 1e-6))), lp_bound, red.stats)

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
            x0[v:] = (red.rows[light].astype(np.float64) @ x0[:v] >= need[light]).astype(float)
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


def _dual_bound(h, lp, a: sp.csr_matrix) -> float:
    """A lower bound on the LP from whatever row duals an interrupted solve left (its objective
    bounds nothing): by weak duality, for duals of the right signs (>= 0 on >= rows, <= 0 on <=
    rows), sum_i y_i b_i + sum_j min over the column's box of (c_j - a_j' y) x_j."""
    y = np.asarray(h.getSolution().row_dual, dtype=np.float64)
    lower, upper = np.asarray(lp.row_lower_), np.asarray(lp.row_upper_)
    if len(y) != len(lower):
        return 0.0
    y = np.where(np.isfinite(lower), np.maximum(y, 0.0), np.minimum(y, 0.0))
    b = np.where(y > 0, lower, np.where(y < 0, upper, 0.0))
    reduced = np.asarray(lp.col_cost_) - a.T @ y
    lo, hi = np.asarray(lp.col_lower_), np.asarray(lp.col_upper_)
    return max(0.0, float(y @ b + np.minimum(reduced * lo, reduced * hi).sum()))


#: `best` may create solvers in two threads; the file-descriptor swap below must not interleave.
_STDOUT_LOCK = threading.Lock()


def _quiet_highs(highspy):
    """A silent solver; its licence banner goes to stderr so stdout stays clean for --json."""
    import os
    import sys

    with _STDOUT_LOCK:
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
