"""Every planning method behind one call: ``plan(instance, method, rcc, ...) -> Plan``.

This module sits above :mod:`viewplan.planners` (greedy family, exact) and :mod:`viewplan.rl`
(the learning agents), which do not import each other's dispatch. The names, what each method reads
and supports, and their checks are in :mod:`viewplan.registry`.
"""

from __future__ import annotations

import time

from . import planners, registry
from .checks import check_pair_views
from .coverage import Instance
from .errors import InvalidInputError
from .pairs import Pairs
from .planners import exact
from .planners.bounds import counting
from .planners.record import Plan

__all__ = ["plan", "run"]


def plan(instance: Instance, method: str = "greedy", rcc: float = 1.0, time_limit: float = registry.TIME_LIMIT_S,
         prune_views: bool = False, beam_width: int = registry.BEAM_WIDTH, progress=None, views_per_face: int = 1,
         pairs: Pairs | None = None, **agent_options) -> Plan:
    """Plan with any method of :data:`viewplan.registry.METHODS`, checking the arguments first;
    ``pairs`` (:func:`viewplan.pairs.pairs`, with ``views_per_face`` >= 2) asks two of each face's
    views to triangulate it; ``agent_options`` go to :func:`viewplan.rl.planning.plan_with_agent`
    (episodes, seed, model, start, callback, ...)."""
    m, _ = registry.parse(method)
    rcc = registry.check_rcc(rcc)
    registry.check_views_per_face(m, views_per_face)
    if pairs is not None:
        check_pair_views(views_per_face)
    return run(instance, m, method, rcc, time_limit, prune_views, beam_width, progress, views_per_face,
               pairs, **agent_options)


def run(instance: Instance, m: registry.Method, method: str, rcc: float, time_limit: float, prune_views: bool,
        beam_width: int, progress, views_per_face: int, pairs: Pairs | None = None, **agent_options) -> Plan:
    """:func:`plan` with checked arguments (a :class:`viewplan.spec.JobSpec` checked them): ``m`` is
    the registry entry of the full method string ``method``."""
    if instance.coverable_area <= 0:
        raise InvalidInputError("no candidate view sees any face", "cameras")
    start = time.perf_counter()
    if views_per_face > 1:
        from .planners.multiview import plan_k

        out = plan_k(instance, m.name, rcc, views_per_face, time_limit, pairs)
        out.seconds = time.perf_counter() - start
        return out
    if m.kind == "best":
        from .planners.best import plan_best

        out = plan_best(instance, rcc, time_limit, beam_width, progress)
    elif m.kind == "exact":
        best = min((planners.heuristic(instance, h, rcc) for h in ("greedy", "textbook-greedy")),
                   key=lambda p: p.n_views)
        warm = planners.prune(instance, best.views, rcc)
        result = exact.solve(instance, rcc, time_limit, warm_start=warm, deadline=start + time_limit)
        views = result.views if result.views and len(result.views) <= len(warm) else warm
        bound = min(len(views), max(result.lower_bound, counting(instance, rcc)))
        out = Plan(method="exact", views=views, coverage=planners.coverage_of(instance, views), rcc=rcc,
                   n_candidates=instance.n_views,
                   optimal=(result.optimal and views == result.views) or bound == len(views),
                   lower_bound=bound, lp_bound=result.lp_bound, params={"time_limit": time_limit},
                   trace=[f"reductions: {result.stats}"])
    elif m.kind == "agent":
        from .rl import planning

        out = planning.plan_with_agent(instance, m.name, rcc, time_limit=time_limit, **agent_options)
    else:
        out = planners.heuristic(instance, method, rcc)
    if prune_views:
        before = out.n_views
        out.views = planners.prune(instance, out.views, rcc)
        out.coverage = planners.coverage_of(instance, out.views)
        out.lambdas = None if out.lambdas is None or before == out.n_views else out.lambdas
        out.trace.append(f"pruned {before - out.n_views} redundant views")
        out.params["prune"] = True
    out.seconds = time.perf_counter() - start
    return out
