"""The minimum number of views with ``k`` views per face and a triangulation range, as an integer
program (HiGHS) on the whole instance, with its proven bound.

Columns: ``x_v`` (a view is selected), ``c_f`` (a face that some two candidates triangulate is
covered: fixed to 1 at RCC 1)
and, for each face's candidate ``e`` that has a partner in range, ``w_e`` (continuous in [0, 1]).
Rows, per face: ``sum x >= need_f c_f`` (its views); ``w_e <= x_e`` and ``w_e <= sum of its
partners' x`` (so ``w_e > 0`` only for a selected pair in range, as x is integer) and
``sum_e w_e >= c_f`` for a face that two candidates can triangulate; then ``sum a_f c_f >=`` the
RCC's area.
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from .._kernels import pairs_in_range
from ..coverage import Instance
from ..pairs import PairCover, Pairs
from .exact import MODEL_NNZ_PER_S, ExactResult, _quiet_highs
from .reductions import required_weight


def solve(instance: Instance, p: Pairs, rcc: float, k: int, warm_start: list[int], deadline: float) -> ExactResult:
    """Fewest views reaching the RCC, warm-started with a plan that reaches it; stops at ``deadline``
    (a ``time.perf_counter()`` value) with the best plan found and its bound."""
    import highspy

    faces = np.flatnonzero(p.has_pair)  # the faces a plan can cover
    n_f, v = len(faces), instance.n_views
    row_of = np.full(instance.mesh.n_faces, -1, dtype=np.int64)
    row_of[faces] = np.arange(n_f)
    entry_face = row_of[p.faces]
    ent = np.flatnonzero(entry_face >= 0)
    w_ent = np.flatnonzero(p.pairable)  # all in those faces
    n_w = len(w_ent)
    nnz = len(ent) + 2 * n_f + 4 * n_w + 2 * p.n_pairs
    left = deadline - time.perf_counter()
    if nnz > MODEL_NNZ_PER_S * left:  # before the pairs are listed: they alone can take gigabytes
        return ExactResult([], False, 1, None, {"solver": f"not run: {nnz} non-zeros, {max(left, 0):.1f} s left"})
    a_ent, b_ent = pairs_in_range(p.indptr, p.dirs, *p.cosines, p.n_pairs)
    w_col = np.full(len(p.views), -1, dtype=np.int64)
    w_col[w_ent] = v + n_f + np.arange(n_w)
    need = np.minimum(k, np.diff(p.indptr)[faces]).astype(np.float64)
    full = rcc >= 1.0
    ncol = v + n_f + n_w
    r, c = np.arange(n_w), v + np.arange(n_f)
    inf = highspy.kHighsInf
    blocks = [  # (rows, columns, values, row lower bounds, row upper bounds)
        # each face's views, less need_f c_f, >= 0
        (np.concatenate([entry_face[ent], np.arange(n_f)]), np.concatenate([p.views[ent], c]),
         np.concatenate([np.ones(len(ent)), -need]), np.zeros(n_f), np.full(n_f, inf)),
        # w_e - x_e <= 0
        (np.concatenate([r, r]), np.concatenate([w_col[w_ent], p.views[w_ent]]),
         np.concatenate([np.ones(n_w), -np.ones(n_w)]), np.full(n_w, -inf), np.zeros(n_w)),
        # w_e - (its partners' x) <= 0, both ways round for each pair in range
        (np.concatenate([r, np.searchsorted(w_ent, np.concatenate([a_ent, b_ent]))]),
         np.concatenate([w_col[w_ent], p.views[np.concatenate([b_ent, a_ent])]]),
         np.concatenate([np.ones(n_w), -np.ones(2 * len(a_ent))]), np.full(n_w, -inf), np.zeros(n_w)),
        # each face's w, less c_f, >= 0
        (np.concatenate([entry_face[w_ent], np.arange(n_f)]), np.concatenate([w_col[w_ent], c]),
         np.concatenate([np.ones(n_w), -np.ones(n_f)]), np.zeros(n_f), np.full(n_f, inf)),
    ]
    if not full:
        blocks.append((np.zeros(n_f, dtype=np.int64), c, instance.mesh.face_areas[faces],
                       [required_weight(rcc, p.coverable_area)], [inf]))
    offset, rows = 0, []
    for b in blocks:
        rows.append(b[0] + offset)
        offset += len(b[3])
    a = sp.csr_matrix((np.concatenate([b[2] for b in blocks]), (np.concatenate(rows),
                                                                np.concatenate([b[1] for b in blocks]))),
                      shape=(offset, ncol))
    lower = np.concatenate([b[3] for b in blocks])
    upper = np.concatenate([b[4] for b in blocks])

    h = _quiet_highs(highspy)
    h.setOptionValue("time_limit", max(0.05, deadline - time.perf_counter()))
    h.setOptionValue("mip_rel_gap", 0.0)
    h.setOptionValue("presolve", "off")  # as exact.solve's k > 1 model: with a warm start

    def stop_at_deadline(event):
        if time.perf_counter() > deadline:
            event.interrupt()

    h.cbSimplexInterrupt += stop_at_deadline
    h.cbMipInterrupt += stop_at_deadline
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = ncol, offset
    lp.col_cost_ = np.concatenate([np.ones(v), np.zeros(n_f + n_w)])
    lp.col_lower_ = np.concatenate([np.zeros(v), np.full(n_f, 1.0 if full else 0.0), np.zeros(n_w)])
    lp.col_upper_ = np.ones(ncol)
    lp.row_lower_, lp.row_upper_ = lower, upper
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = a.indptr, a.indices, a.data
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = ncol, offset
    h.passModel(lp)
    n_int = v + n_f  # x and c; w stays continuous
    h.changeColsIntegrality(n_int, np.arange(n_int, dtype=np.int32), np.full(n_int, highspy.HighsVarType.kInteger))
    state = PairCover(instance, p, k, warm_start)
    x0 = np.zeros(ncol)
    x0[warm_start] = 1.0
    x0[v:v + n_f] = state.done[faces]
    x0[w_col[w_ent]] = (x0[p.views[w_ent]] > 0) & state.partnered[w_ent]
    sol = highspy.HighsSolution()
    sol.col_value = x0
    sol.value_valid = True
    h.setSolution(sol)
    h.run()
    info, status = h.getInfo(), h.getModelStatus()
    x = np.asarray(h.getSolution().col_value[:v])
    views = sorted(int(i) for i in np.flatnonzero(x > 0.5))
    dual = info.mip_dual_bound if np.isfinite(info.mip_dual_bound) else 1.0
    bound = max(1, int(np.ceil(dual - 1e-6)))
    optimal = status == highspy.HighsModelStatus.kOptimal or bool(views and bound >= len(views))
    return ExactResult(views, optimal, len(views) if optimal else bound, None,
                       {"solver": f"{ncol} columns, {offset} rows, {a.nnz} non-zeros"})
