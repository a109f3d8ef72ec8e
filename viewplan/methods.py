"""Every planning method behind one call: ``plan(instance, method, rcc, ...) -> Plan``.

This module sits above :mod:`viewplan.planners` (greedy family, exact) and :mod:`viewplan.rl`
(the learning agents), which do not import each other's dispatch.
"""

from __future__ import annotations

import time

from . import planners
from .coverage import Instance
from .errors import InvalidInputError
from .planners import exact
from .planners.record import Plan, check_rcc
from .rl.planning import AGENT_CLASSES

AGENTS = tuple(AGENT_CLASSES)
#: Methods that plan with more than one view per face (``views_per_face``).
K_METHODS = ("greedy", "exact", "best")


def check_views_per_face(method: str, k: int) -> None:
    """More than one view per face works with :data:`K_METHODS` only."""
    name, _ = parse_method(method)
    if k > 1 and name not in K_METHODS:
        raise InvalidInputError(f"more than one view per face works with {', '.join(K_METHODS)}, not {method} "
                                "(the paper's boundary term is for one)", "views_per_face")
METHODS = planners.HEURISTICS + ("lambda-greedy:λ", "exact", "best") + AGENTS


def parse_method(method: str) -> tuple[str, float | None]:
    """``'lambda-greedy:0.5'`` -> ``('lambda-greedy', 0.5)``, ``'td'`` -> ``('td', None)``; validates."""
    name, _, arg = str(method).partition(":")
    if name == "lambda-greedy":
        return name, planners.parse_lambda(method)
    if arg or name not in planners.HEURISTICS + ("exact", "best") + AGENTS:
        raise InvalidInputError(f"unknown method {method!r}; use one of {', '.join(METHODS)}", "method")
    return name, None


def plan(instance: Instance, method: str = "greedy", rcc: float = 1.0, time_limit: float = 60.0,
         prune_views: bool = False, beam_width: int = 8, progress=None, views_per_face: int = 1,
         **agent_options) -> Plan:
    """Plan with any of :data:`METHODS`; ``agent_options`` go to
    :func:`viewplan.rl.planning.plan_with_agent` (episodes, seed, model, start, callback, ...)."""
    name, _ = parse_method(method)
    rcc = check_rcc(rcc)
    if instance.coverable_area <= 0:
        raise InvalidInputError("no candidate view sees any face", "cameras")
    start = time.perf_counter()
    check_views_per_face(method, views_per_face)
    if views_per_face > 1:
        from .planners.multiview import plan_k

        out = plan_k(instance, name, rcc, views_per_face, time_limit)
        out.seconds = time.perf_counter() - start
        return out
    if name == "best":
        from .planners.best import plan_best

        out = plan_best(instance, rcc, time_limit, beam_width, progress)
    elif name == "exact":
        best = min((planners.heuristic(instance, m, rcc) for m in ("greedy", "textbook-greedy")),
                   key=lambda p: p.n_views)
        warm = planners.prune(instance, best.views, rcc)
        result = exact.solve(instance, rcc, time_limit, warm_start=warm, deadline=start + time_limit)
        views = result.views if result.views and len(result.views) <= len(warm) else warm
        out = Plan(method="exact", views=views, coverage=planners.coverage_of(instance, views), rcc=rcc,
                   n_candidates=instance.n_views, optimal=result.optimal and views == result.views,
                   lower_bound=result.lower_bound, lp_bound=result.lp_bound, params={"time_limit": time_limit},
                   trace=[f"reductions: {result.stats}"])
    elif name in AGENTS:
        from .rl import planning

        out = planning.plan_with_agent(instance, name, rcc, time_limit=time_limit, **agent_options)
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
