"""Exact minimum number of views as an integer program (HiGHS), with bounds.

RCC = 1 is set cover over the coverable faces; RCC < 1 is area-weighted partial cover
(``y_r <= sum x_v`` per face class, ``sum a_r y_r >= rcc * A(U)``), both on the instance as
:mod:`.reductions` leaves it (a forced class is a set-cover row ``sum x >= 1``, no y). The solver is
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
from .reductions import Reduced, reduce, required_weight

#: Non-zeros of the reduced model HiGHS is given per second left: a larger model is not built, as
#: neither building it nor HiGHS's first LP would end in time (1.15M classes x 500 views, 30M
#: non-zeros: over 30 s and 7 GB, docs/benchmarks.md).
MODEL_NNZ_PER_S = 2e5
#: ... nor are the reductions run when even a model this many times smaller than the matrix would be
#: too large (Lucy's reductions leave a fifth of its rows; on 4M faces x 2,000 views they alone took
#: 28 s and 7 GB).
REDUCTION_GAIN = 20


@dataclass
class ExactResult:
    views: list[int]
    optimal: bool
    lower_bound: int
    lp_bound: float | None  # None: the model was solved without its LP bound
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
    if instance.seen.nnz > REDUCTION_GAIN * MODEL_NNZ_PER_S * (deadline - time.perf_counter()):
        return ExactResult([], False, 1, 0.0, {"solver": f"not run: {instance.seen.nnz} (view, face) pairs, "
                                                     f"{max(deadline - time.perf_counter(), 0):.1f} s left"})
    red = reduce(instance, rcc, deadline=time.perf_counter() + 0.3 * max(0.0, deadline - time.perf_counter()), k=k)
    left = deadline - time.perf_counter()
    if red.rows.nnz > MODEL_NNZ_PER_S * left:
        red.stats["solver"] = f"not run: {red.rows.nnz} non-zeros after the reductions, {max(left, 0):.1f} s left"
        return ExactResult([], False, 1, 0.0, red.stats)
    need = np.minimum(k, np.diff(red.rows.indptr)).astype(np.float64)  # per face class
    forced = np.ones(red.rows.shape[0], dtype=bool) if red.forced is None else red.forced
    # what the free classes (the y columns) must add to the forced and the covered ones
    target = required_weight(rcc, red.total_weight) - red.covered_weight - float(red.weights[forced].sum())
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
