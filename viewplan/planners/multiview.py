"""Multi-view coverage (``--views-per-face K``): a face counts once K selected views see it.

Photogrammetry needs every surface point in at least two images. A face seen by fewer than K
candidates needs all of them (:func:`viewplan.coverage.requirement`); the plan's trace says how
many faces that is. The paper's boundary term is for K = 1, so here greedy is the area rule alone:
each step takes the view adding the most area still short of its requirement.

With a triangulation range (:mod:`viewplan.pairs`), a view's gain counts a face's area once for
adding a view it still needs and once for pairing it with a selected view; when no view gains, the
view that could pair the most area is taken (every face not yet paired has such a view, so greedy
always ends). ``exact`` and ``best`` then
solve :mod:`.pair_exact`'s model, as no reduction of the one-view set cover keeps pairs.
"""

from __future__ import annotations

import time

import numpy as np

from ..coverage import Instance, requirement
from ..pairs import PairCover, Pairs, coverage
from .prune import coverage_from_counts, coverage_of, prune
from .record import Plan, meets


def coverage_k(instance: Instance, views, k: int, p: Pairs | None = None) -> float:
    """Relative coverage with ``k`` views per face, triangulated by ``p`` when given."""
    return coverage_of(instance, views, k) if p is None else coverage(instance, p, views, k)


def greedy_k(instance: Instance, rcc: float, k: int, deadline: float | None = None,
             p: Pairs | None = None) -> list[int]:
    """Views in the order taken; ties to the lowest index."""
    if p is not None:
        return _greedy_pairs(instance, rcc, k, p, deadline)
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


def _greedy_pairs(instance: Instance, rcc: float, k: int, p: Pairs, deadline: float | None) -> list[int]:
    areas, faces = instance.mesh.face_areas, p.faces
    state = PairCover(instance, p, k)
    chosen: list[int] = []
    taken = np.zeros(instance.n_views, dtype=bool)
    while not meets(state.coverage(), rcc):
        if deadline is not None and time.perf_counter() > deadline and chosen:
            break
        open_ = (p.has_pair & ~state.done)[faces] & ~taken[p.views]
        unpaired = ~state.paired[faces]
        gain = np.zeros(instance.n_views)
        # a face's area for each requirement the view advances: a count, a pair; else opening a pair
        for tier in (((state.counts < state.need)[faces], unpaired & state.partnered), (unpaired & p.pairable,)):
            for advances in tier:
                hit = open_ & advances
                gain += np.bincount(p.views[hit], weights=areas[faces[hit]], minlength=instance.n_views)
            if gain.max() > 0:
                break
        view = int(np.argmax(gain))
        if gain[view] <= 0:
            break
        chosen.append(view)
        taken[view] = True
        state.add(view)
    return chosen


def prune_k(instance: Instance, views: list[int], rcc: float, k: int, p: Pairs | None = None,
            deadline: float | None = None) -> list[int]:
    """:func:`.prune.prune`; with a triangulation range, each trial's coverage is taken afresh (a
    dropped view can unpair faces that its count alone would not show)."""
    if p is None:
        return prune(instance, views, rcc, k, deadline)
    kept = list(views)
    for view in reversed(views):
        if deadline is not None and time.perf_counter() > deadline:
            break
        trial = list(kept)
        trial.remove(view)
        if trial and meets(coverage(instance, p, trial, k), rcc):
            kept = trial
    return kept


def untriangulated(p: Pairs, instance: Instance) -> tuple[int, float]:
    """Coverable faces that no two candidates triangulate: how many, and their share of the area."""
    lone = instance.coverable & ~p.has_pair
    return int(lone.sum()), float(instance.mesh.face_areas[lone].sum()) / instance.coverable_area


def short_faces(instance: Instance, k: int) -> int:
    """Coverable faces seen by fewer than k candidates."""
    n = instance.face_view_counts
    return int(((n > 0) & (n < k)).sum())


def plan_k(instance: Instance, method: str, rcc: float, k: int, time_limit: float, p: Pairs | None = None) -> Plan:
    """``greedy``, ``exact`` or ``best`` (greedy, pruned, then exact warm-started) with k views per
    face, triangulated by ``p`` when given."""
    from . import exact, pair_exact

    t0 = time.perf_counter()
    deadline = t0 + time_limit
    views = greedy_k(instance, rcc, k, deadline, p)
    found_by, history = "greedy", [[round(time.perf_counter() - t0, 4), len(views), 1]]
    optimal, bound, lp_bound = None, None, None
    if method in ("exact", "best"):
        pruned = prune_k(instance, views, rcc, k, p, deadline)
        if len(pruned) < len(views):
            views, found_by = pruned, "greedy+prune"
        if p is None:
            result = exact.solve(instance, rcc, time_limit, warm_start=views, deadline=deadline, k=k)
        else:
            result = pair_exact.solve(instance, p, rcc, k, views, deadline)
        lp_bound, bound = result.lp_bound, max(1, result.lower_bound)
        if result.views and len(result.views) < len(views) and meets(coverage_k(instance, result.views, k, p), rcc):
            views, found_by = result.views, "exact"
        optimal = bool(result.optimal and len(views) <= len(result.views or views)) or bound >= len(views)
        bound = len(views) if optimal else min(bound, len(views))
        history.append([round(time.perf_counter() - t0, 4), len(views), bound])
    trace = [f"{k} views per face"]
    params: dict = {"views_per_face": k}
    short = short_faces(instance, k)
    if short:
        trace.append(f"{short} faces are seen by fewer than {k} candidates: they need every view that sees them")
    if p is not None:
        params["triangulation_angle"] = list(p.angle_deg)
        trace.append(f"two of them at {p.angle_deg[0]:g}-{p.angle_deg[1]:g} degrees at the face")
        lone, share = untriangulated(p, instance)
        if lone:
            trace.append(f"{lone} faces ({share:.1%} of the coverable area) have no two candidates at such an "
                         "angle: no plan covers them, and coverage is of the other faces")
    return Plan(method=method, views=views, coverage=coverage_k(instance, views, k, p), rcc=rcc,
                n_candidates=instance.n_views, seconds=time.perf_counter() - t0, optimal=optimal,
                lower_bound=bound, lp_bound=lp_bound, found_by=found_by if method == "best" else None,
                history=history if method == "best" else None, params=params, trace=trace)
