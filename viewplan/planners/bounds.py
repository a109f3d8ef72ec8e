"""Lower bounds on the number of views that cost one pass over the matrix, at any size."""

from __future__ import annotations

import numpy as np

from .._kernels import row_sums
from ..coverage import Instance
from .prune import view_counts
from .record import RCC_TOLERANCE


def fewest_reaching(sizes: np.ndarray, target: float) -> int:
    """The fewest of ``sizes`` whose largest sum to at least ``target`` (len + 1 when all fall short)."""
    if target <= 0:
        return 0
    total = np.cumsum(np.sort(np.asarray(sizes, dtype=np.float64))[::-1])
    return int(np.searchsorted(total, target, side="left")) + 1


def counting(instance: Instance, rcc: float) -> int:
    """Views every plan that meets ``rcc`` needs, by counting (never less than 1).

    Below RCC 1: the fewest candidates whose largest areas reach the covered area the RCC asks for
    (no plan of fewer covers as much, overlaps aside). At RCC 1 every coverable face is covered: the
    candidates that alone see some face are in every plan, and the faces they leave take at least the
    fewest other candidates whose largest counts of those faces add up to them.
    """
    target = (rcc - RCC_TOLERANCE) * instance.coverable_area
    by_area = fewest_reaching(instance.view_areas, target * (1 - 1e-12))
    if rcc < 1.0:
        return max(1, by_area)
    m = instance.seen
    indptr, views = instance.face_views
    sole = np.unique(views[indptr[:-1][instance.face_view_counts == 1]]).astype(np.int64)
    left = instance.coverable & (view_counts(instance, sole) == 0)
    n_left = int(left.sum())
    if n_left == 0:
        return max(1, len(sole), by_area)
    sizes = row_sums(m.indptr, m.indices, left.astype(np.float64))  # each candidate's faces of those left
    sizes[sole] = 0
    return max(1, by_area, len(sole) + fewest_reaching(sizes, n_left))
