"""Planners of the greedy family, the exact solver, and the Plan record they return.

Methods here: ``greedy`` (NBV(0) from an empty start), ``alternating`` (greedy first step, then
λ = 1, 0, 1, ...), ``lambda-greedy:λ`` (fixed λ), ``textbook-greedy`` (largest new area, no
overlap rule), ``multistart-greedy`` (NBV(0) from the best single-view start); ``exact`` lives in
:mod:`.exact`. :func:`viewplan.methods.plan` dispatches every method, the learning agents included.
"""

from __future__ import annotations

import time

import numpy as np

from ..coverage import Instance
from ..errors import InvalidInputError
from . import greedy
from .prune import coverage_of, prune
from .record import Plan, check_rcc, meets

HEURISTICS = ("greedy", "alternating", "textbook-greedy", "multistart-greedy")

__all__ = ["HEURISTICS", "Plan", "check_rcc", "coverage_of", "heuristic", "meets", "parse_lambda", "prune"]


def parse_lambda(method: str) -> float:
    """``'lambda-greedy:0.5'`` -> 0.5."""
    _, _, arg = str(method).partition(":")
    try:
        lam = float(arg)
    except ValueError:
        raise InvalidInputError(f"lambda-greedy needs a number, as in lambda-greedy:0.5 (got {method!r})",
                                "method") from None
    if not (lam >= 0 and lam < float("inf")):
        raise InvalidInputError(f"λ must be a finite number >= 0, got {arg}", "method")
    return lam


def heuristic(instance: Instance, method: str, rcc: float) -> Plan:
    """Run one of the greedy-family planners."""
    name = str(method).partition(":")[0]
    lam = parse_lambda(method) if name == "lambda-greedy" else None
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
        state, lambdas, trace = greedy.multistart(instance, rcc, np.flatnonzero(instance.view_sizes > 0))
    else:
        raise InvalidInputError(f"{method!r} is not a greedy-family method", "method")
    return Plan(method=method, views=list(state.chosen), coverage=state.coverage, rcc=rcc,
                n_candidates=instance.n_views, seconds=time.perf_counter() - start, lambdas=lambdas, trace=trace)
