"""Planners: ``plan(instance, method, ...)`` returns a :class:`Plan`.

Methods: ``greedy`` (NBV(0) from an empty start), ``alternating`` (greedy first step, then
λ = 1, 0, 1, ...), ``lambda-greedy:λ`` (fixed λ), ``textbook-greedy`` (largest new area, no
overlap rule), ``multistart-greedy`` (NBV(0) from the best single-view start), ``exact``
(HiGHS with reductions), and the learning agents ``sarsa``, ``watkins-q``, ``td`` (see
:mod:`viewplan.rl`).
"""

from __future__ import annotations

import time

import numpy as np

from ..coverage import Instance
from ..errors import InvalidInputError
from . import exact, greedy
from .plan import Plan, check_rcc, meets
from .prune import coverage_of, prune

HEURISTICS = ("greedy", "alternating", "textbook-greedy", "multistart-greedy")
AGENTS = ("sarsa", "watkins-q", "td")
METHODS = HEURISTICS + ("lambda-greedy:λ", "exact") + AGENTS

__all__ = ["Plan", "plan", "parse_method", "coverage_of", "prune", "meets", "METHODS"]


def parse_method(method: str) -> tuple[str, float | None]:
    """``'lambda-greedy:0.5'`` -> ``('lambda-greedy', 0.5)``; validates the name."""
    name, _, arg = str(method).partition(":")
    if name == "lambda-greedy":
        try:
            lam = float(arg)
        except ValueError:
            raise InvalidInputError(f"lambda-greedy needs a number, as in lambda-greedy:0.5 (got {method!r})",
                                    "method") from None
        if not (lam >= 0 and lam < float("inf")):
            raise InvalidInputError(f"λ must be a finite number >= 0, got {arg}", "method")
        return name, lam
    if arg or name not in HEURISTICS + ("exact",) + AGENTS:
        raise InvalidInputError(f"unknown method {method!r}; use one of {', '.join(METHODS)}", "method")
    return name, None


def heuristic(instance: Instance, method: str, rcc: float) -> Plan:
    """Run one of the greedy-family planners."""
    name, lam = parse_method(method)
    rcc = check_rcc(rcc)
    start = time.perf_counter()
    if name == "greedy":
        state, lambdas, trace = greedy.run(instance, rcc, lambda k: 0.0)
    elif name == "alternating":
        state, lambdas, trace = greedy.run(instance, rcc, greedy.alternating)
    elif name == "lambda-greedy":
        state, lambdas, trace = greedy.run(instance, rcc, lambda k: lam)
    elif name == "textbook-greedy":
        state, lambdas, trace = greedy.run(instance, rcc, lambda k: 0.0, overlap_rule=False)
        lambdas = None
    elif name == "multistart-greedy":
        # NBV(0) from every single-view start, as the agents' rollouts do: separates what the
        # agents gain from choosing λ from what they gain from choosing the start
        runs = []
        for view in np.flatnonzero(np.diff(instance.seen.indptr) > 0):
            start_state = instance.state()
            start_state.add(int(view))
            runs.append(greedy.run(instance, rcc, lambda k: 0.0, state=start_state))
        state, lambdas, trace = min(runs, key=lambda r: len(r[0].chosen))
    else:
        raise InvalidInputError(f"{method!r} is not a greedy-family method", "method")
    return Plan(method=method, views=list(state.chosen), coverage=state.coverage, rcc=rcc,
                n_candidates=instance.n_views, seconds=time.perf_counter() - start, lambdas=lambdas, trace=trace)


def plan(instance: Instance, method: str = "greedy", rcc: float = 1.0, time_limit: float = 60.0,
         prune_views: bool = False, **agent_options) -> Plan:
    """Plan with any method; see the module docstring. ``agent_options`` go to the RL agents."""
    name, _ = parse_method(method)
    rcc = check_rcc(rcc)
    if instance.coverable_area <= 0:
        raise InvalidInputError("no candidate view sees any face", "cameras")
    start = time.perf_counter()
    if name == "exact":
        best = min((heuristic(instance, m, rcc) for m in ("greedy", "textbook-greedy")), key=lambda p: p.n_views)
        warm = prune(instance, best.views, rcc)
        result = exact.solve(instance, rcc, time_limit, warm_start=warm)
        views = result.views if result.views and len(result.views) <= len(warm) else warm
        out = Plan(method="exact", views=views, coverage=coverage_of(instance, views), rcc=rcc,
                   n_candidates=instance.n_views, optimal=result.optimal and views == result.views,
                   lower_bound=result.lower_bound, lp_bound=result.lp_bound, params={"time_limit": time_limit},
                   trace=[f"reductions: {result.stats}"])
    elif name in AGENTS:
        from ..rl import planning

        out = planning.plan_with_agent(instance, name, rcc, **agent_options)
    else:
        out = heuristic(instance, method, rcc)
    if prune_views:
        before = out.n_views
        out.views = prune(instance, out.views, rcc)
        out.coverage = coverage_of(instance, out.views)
        out.lambdas = None if out.lambdas is None or before == out.n_views else out.lambdas
        out.trace.append(f"pruned {before - out.n_views} redundant views")
        out.params["prune"] = True
    out.seconds = time.perf_counter() - start
    return out
