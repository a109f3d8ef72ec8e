"""Relative coverage of a set of views, and redundancy pruning: drop views whose removal keeps the RCC.

Both take ``k``, the views each face needs (``--views-per-face``; 1 is the paper's coverage).
"""

from __future__ import annotations

import time

import numpy as np

from ..coverage import Instance, relative, requirement
from .record import meets


def coverage_of(instance: Instance, views, k: int = 1) -> float:
    """Relative coverage A(X)/A(U): the area of the faces seen by their requirement
    (:func:`viewplan.coverage.requirement`) of the given views, over the coverable area."""
    views = list(views)
    if not views:
        return 0.0
    return coverage_from_counts(instance, view_counts(instance, views), requirement(instance, k))


def view_counts(instance: Instance, views) -> np.ndarray:
    """(F,) int64 how many of ``views`` (repeats counted) see each face, one row at a time: no copy of
    the plan's rows (a 1,104-view plan on 4M faces holds 125M pairs)."""
    m = instance.seen
    counts = np.zeros(m.shape[1], dtype=np.int64)
    for v in views:
        counts[m.indices[m.indptr[v]:m.indptr[v + 1]]] += 1  # a row's faces are distinct
    return counts


def coverage_from_counts(instance: Instance, counts: np.ndarray, need: np.ndarray) -> float:
    """The same from (F,) counts of the views seeing each face and (F,) requirements."""
    done = (counts >= need) & (need > 0)
    return relative(instance, float(instance.mesh.face_areas[done].sum()), int(done.sum()))


def prune(instance: Instance, views: list[int], rcc: float, k: int = 1, deadline: float | None = None) -> list[int]:
    """Try dropping each view, latest first (late views tend to add least); keep order. Past
    ``deadline`` (``time.perf_counter()``) the views not yet tried stay.

    Each trial updates the plan's per-face view counts by the dropped view's row and the covered
    area by the faces it would leave short. The test is :func:`coverage_of`'s: at RCC 1 a count of
    faces; below, the area, summed again over every face (as :func:`coverage_of` sums it) only when
    the running total lies within a hair of the RCC, where its rounding could decide."""
    need = requirement(instance, k)
    m, areas = instance.seen, instance.mesh.face_areas
    counts = view_counts(instance, views)
    done = (counts >= need) & (need > 0)
    n_done, covered = int(done.sum()), float(areas[done].sum())
    total = instance.coverable_area
    kept = list(views)
    for view in reversed(views):
        if deadline is not None and time.perf_counter() > deadline:
            break
        times = kept.count(view)
        if times == 0 or times == len(kept):
            continue
        faces = m.indices[m.indptr[view]:m.indptr[view + 1]]
        before = counts[faces]
        lost = faces[(before >= need[faces]) & (before - times < need[faces])]
        n_after, after = n_done - len(lost), covered - float(areas[lost].sum())
        counts[faces] -= times
        if rcc >= 1.0 or abs(after - rcc * total) > NEAR * total:
            ok = meets(relative(instance, after, n_after), rcc)
        else:
            ok = meets(coverage_from_counts(instance, counts, need), rcc)
        if ok:
            kept = [v for v in kept if v != view]
            n_done, covered = n_after, after
        else:
            counts[faces] += times
    return kept


#: Relative distance from the RCC within which a trial's coverage is summed afresh (the running total
#: is off by far less; the RCC test's own slack is 1e-9).
NEAR = 1e-7
