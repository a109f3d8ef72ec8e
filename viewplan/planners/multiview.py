"""Multi-view coverage (``--views-per-face K``): a face counts once K selected views see it.

Photogrammetry needs every surface point in at least two images. A face seen by fewer than K
candidates needs all of them (:func:`viewplan.coverage.requirement`); the plan's trace says how
many faces that is. The paper's boundary term is for K = 1, so here greedy is the area rule alone:
each step takes the view adding the most area still short of its requirement.
"""

from __future__ import annotations

import time

import numpy as np

from ..coverage import Instance, requirement
from .prune import coverage_from_counts, coverage_of, prune
from .record import Plan, meets


def greedy_k(instance: Instance, rcc: float, k: int, deadline: float | None = None) -> list[int]:
    """Views in the order taken; ties to the lowest index."""
    areas = instance.mesh.face_areas
    need = requirement(instance, k)
    counts = np.zeros(instance.mesh.n_faces, dtype=np.int64)
    chosen: list[int] = []
    taken = np.zeros(instance.n_views, dtype=bool)
    while not meets(coverage_from_counts(instance, counts, need), rcc):
        if deadline is not None and time.perf_counter() > deadline and chosen:
            break
        gain = np.asarray(instance.seen @ (areas * (counts < need))).ravel()
        gain[taken] = -1.0
        view = int(np.argmax(gain))
        if gain[view] <= 0:
            break
        chosen.append(view)
        taken[view] = True
        counts[instance.seen.indices[instance.seen.indptr[view]:instance.seen.indptr[view + 1]]] += 1
    return chosen


def short_faces(instance: Instance, k: int) -> int:
    """Coverable faces seen by fewer than k candidates."""
    n = instance.face_view_counts
    return int(((n > 0) & (n < k)).sum())


def plan_k(instance: Instance, method: str, rcc: float, k: int, time_limit: float) -> Plan:
    """``greedy``, ``exact`` or ``best`` (greedy, pruned, then exact warm-started) with k views per face."""
    from . import exact

    t0 = time.perf_counter()
    deadline = t0 + time_limit
    views = greedy_k(instance, rcc, k, deadline)
    found_by, history = "greedy", [[round(time.perf_counter() - t0, 4), len(views), 1]]
    optimal, bound, lp_bound = None, None, None
    if method in ("exact", "best"):
        pruned = prune(instance, views, rcc, k)
        if len(pruned) < len(views):
            views, found_by = pruned, "greedy+prune"
        result = exact.solve(instance, rcc, time_limit, warm_start=views, deadline=deadline, k=k)
        lp_bound, bound = result.lp_bound, max(1, result.lower_bound)
        if result.views and len(result.views) < len(views) and meets(coverage_of(instance, result.views, k), rcc):
            views, found_by = result.views, "exact"
        optimal = bool(result.optimal and len(views) <= len(result.views or views)) or bound >= len(views)
        bound = len(views) if optimal else min(bound, len(views))
        history.append([round(time.perf_counter() - t0, 4), len(views), bound])
    trace = [f"{k} views per face"]
    short = short_faces(instance, k)
    if short:
        trace.append(f"{short} faces are seen by fewer than {k} candidates: they need every view that sees them")
    return Plan(method=method, views=views, coverage=coverage_of(instance, views, k), rcc=rcc,
                n_candidates=instance.n_views, seconds=time.perf_counter() - t0, optimal=optimal,
                lower_bound=bound, lp_bound=lp_bound, found_by=found_by if method == "best" else None,
                history=history if method == "best" else None, params={"views_per_face": k}, trace=trace)
