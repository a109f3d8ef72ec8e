"""Redundancy pruning: drop views whose removal keeps the RCC."""

from __future__ import annotations

import numpy as np

from ..coverage import Instance
from .record import meets


def coverage_of(instance: Instance, views) -> float:
    """Relative coverage A(X)/A(U) of the union of the given views' face sets."""
    views = list(views)
    if not views:
        return 0.0
    covered = np.asarray(instance.seen[views].sum(axis=0)).ravel() > 0
    return float(instance.mesh.face_areas[covered].sum()) / instance.coverable_area


def prune(instance: Instance, views: list[int], rcc: float) -> list[int]:
    """Try dropping each view, latest first (late views tend to add least); keep order."""
    kept = list(views)
    for view in reversed(views):
        trial = [v for v in kept if v != view]
        if trial and meets(coverage_of(instance, trial), rcc):
            kept = trial
    return kept
