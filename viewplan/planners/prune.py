"""Relative coverage of a set of views, and redundancy pruning: drop views whose removal keeps the RCC.

Both take ``k``, the views each face needs (``--views-per-face``; 1 is the paper's coverage).
"""

from __future__ import annotations

import numpy as np

from ..coverage import Instance, relative, requirement
from .record import meets


def coverage_of(instance: Instance, views, k: int = 1) -> float:
    """Relative coverage A(X)/A(U): the area of the faces seen by their requirement
    (:func:`viewplan.coverage.requirement`) of the given views, over the coverable area."""
    views = list(views)
    if not views:
        return 0.0
    return coverage_from_counts(instance, np.asarray(instance.seen[views].sum(axis=0)).ravel(),
                                requirement(instance, k))


def coverage_from_counts(instance: Instance, counts: np.ndarray, need: np.ndarray) -> float:
    """The same from (F,) counts of the views seeing each face and (F,) requirements."""
    done = (counts >= need) & (need > 0)
    return relative(instance, float(instance.mesh.face_areas[done].sum()), int(done.sum()))


def prune(instance: Instance, views: list[int], rcc: float, k: int = 1) -> list[int]:
    """Try dropping each view, latest first (late views tend to add least); keep order.

    Each trial updates the plan's per-face view counts by the dropped view's row and tests them as
    :func:`coverage_of` would (the same counts, the same sum), without summing the plan's rows again."""
    need = requirement(instance, k)
    m = instance.seen
    counts = np.bincount(m[list(views)].indices, minlength=m.shape[1]) if views else np.zeros(m.shape[1], np.int64)
    kept = list(views)
    for view in reversed(views):
        times = kept.count(view)
        if times == 0 or times == len(kept):
            continue
        faces = m.indices[m.indptr[view]:m.indptr[view + 1]]
        counts[faces] -= times
        if meets(coverage_from_counts(instance, counts, need), rcc):
            kept = [v for v in kept if v != view]
        else:
            counts[faces] += times
    return kept
