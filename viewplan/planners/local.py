"""Local search for small plans, the heuristics of ``best``'s portfolio (:mod:`.best`): a beam search
over λ sequences, multistart greedy, two views replaced by one, and k views by k - 1 found by the
branch and bound's own search.
"""

from __future__ import annotations

import time

import numpy as np

from ..coverage import Instance
from . import branch, greedy
from .prune import coverage_of, view_counts
from .record import RCC_TOLERANCE, meets


def beam(instance: Instance, rcc: float, width: int, deadline: float, lambdas=(0.0, 1.0)) -> list[int] | None:
    """Breadth-first over λ sequences keeping the ``width`` states of largest covered area per
    depth (distinct view sets), from the ``width`` single views of largest area; the first state
    to meet the RCC is a plan with the fewest views any kept sequence reaches."""
    areas = instance.view_areas
    starts = [int(v) for v in np.argsort(-areas, kind="stable")[:width] if areas[v] > 0]
    layer = []
    for v in starts:
        s = instance.state()
        s.add(v)
        layer.append(s)
    while layer and time.perf_counter() < deadline:
        done = [s for s in layer if meets(s.coverage, rcc)]
        if done:
            return list(done[0].chosen)
        nxt, seen = [], set()
        for s in layer:
            for lam in lambdas:
                view, _ = greedy.nbv(s, lam)
                if view < 0:
                    continue
                key = frozenset(s.chosen) | {view}
                if key in seen:
                    continue
                seen.add(key)
                nxt.append((s.area + s.gain[view], s, view))
        nxt.sort(key=lambda t: -t[0])
        layer = []
        for _, s, view in nxt[:width]:
            child = s.copy()
            child.add(view)
            layer.append(child)
    return None


def multistart(instance: Instance, rcc: float, deadline: float) -> list[int] | None:
    """NBV(0) from single-view starts, largest area first (the deadline may cut the list short)."""
    areas = instance.view_areas
    found = greedy.multistart(instance, rcc, np.argsort(-areas, kind="stable")[: int((areas > 0).sum())], deadline)
    return list(found[0].chosen) if found and meets(found[0].coverage, rcc) else None


def two_for_one(instance: Instance, views: list[int], rcc: float, deadline: float) -> list[int]:
    """Replace two views of the plan by one candidate while the RCC holds, until no pair can be
    (each pair priced by one sparse product: the area each candidate adds where only those two
    views looked)."""
    views = list(views)
    areas = instance.mesh.face_areas
    target = rcc * instance.coverable_area * (1 - RCC_TOLERANCE)
    improved = True
    while improved and len(views) > 1 and time.perf_counter() < deadline:
        improved = False
        counts = view_counts(instance, views)
        for a in range(len(views)):
            for b in range(a + 1, len(views)):
                if time.perf_counter() > deadline:
                    return views
                pair = instance.seen[[views[a], views[b]]]
                drop = counts - np.asarray(pair.sum(axis=0)).ravel()
                lost = (drop == 0) & (counts > 0)
                kept_area = float(areas[(drop > 0)].sum())
                gain = np.asarray(instance.seen @ (areas * lost)).ravel()
                ok = np.flatnonzero(kept_area + gain >= target)
                if rcc >= 1.0:  # every lost face must come back: count faces, not area
                    need = int(lost.sum())
                    ok = ok[np.asarray(instance.seen[ok] @ lost.astype(np.int64)).ravel() == need] if len(ok) else ok
                if len(ok):
                    views = [v for k, v in enumerate(views) if k not in (a, b)] + [int(ok[0])]
                    improved = True
                    break
            if improved:
                break
    return views


#: Views removed at a time by :func:`cover_with_fewer` (each replaced by one fewer), smallest first.
RECOVER_SIZES = (3, 4)


def cover_with_fewer(instance: Instance, problem: branch.Problem, views: list[int], rcc: float,
                     deadline: float, stop: np.ndarray) -> list[int]:
    """Re-cover after removing k: while some k views of the plan (k in :data:`RECOVER_SIZES`) can
    be replaced by k - 1 (:func:`branch.replace_views`, an exact search per subset), take that plan."""
    views = list(views)
    improved = True
    while improved and time.perf_counter() < deadline:
        improved = False
        for remove in RECOVER_SIZES:
            found = branch.replace_views(problem, views, rcc, remove, deadline, stop)
            if found and meets(coverage_of(instance, found), rcc):  # it has at most len(views) - 1
                views, improved = found, True
                break
    return views
