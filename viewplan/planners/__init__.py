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
from .record import Plan, meets

__all__ = ["Plan", "coverage_of", "heuristic", "meets", "prune"]


def heuristic(instance: Instance, method: str, rcc: float, deadline: float | None = None) -> Plan:
    """Run one of the greedy-family planners (``kind == "heuristic"`` in :mod:`viewplan.registry`);
    ``method`` and ``rcc`` are checked at the edge (:func:`viewplan.methods.plan`, the JobSpec).
    Past ``deadline`` (``time.perf_counter()``) a NBV run stops short of the RCC (multistart-greedy
    takes none)."""
    name, _, arg = str(method).partition(":")
    start = time.perf_counter()
    if name == "greedy":
        state, lambdas, trace = greedy.run(instance, rcc, lambda k: 0.0, state=instance.state(boundary=False),
                                           deadline=deadline)
    elif name == "alternating":
        state, lambdas, trace = greedy.run(instance, rcc, greedy.alternating, deadline=deadline)
    elif name == "lambda-greedy":
        state, lambdas, trace = greedy.run(instance, rcc, lambda k: float(arg), deadline=deadline)
    elif name == "textbook-greedy":
        state, lambdas, trace = greedy.run(instance, rcc, lambda k: 0.0, overlap_rule=False,
                                           state=instance.state(boundary=False), deadline=deadline)
        lambdas = None
    elif name == "multistart-greedy":
        # NBV(0) from every single-view start, as the agents' rollouts do: separates what the
        # agents gain from choosing λ from what they gain from choosing the start
        state, lambdas, trace = greedy.multistart(instance, rcc, np.flatnonzero(instance.view_sizes > 0))
    else:
        raise InvalidInputError(f"{method!r} is not a greedy-family method", "method")
    return Plan(method=method, views=list(state.chosen), coverage=state.coverage, rcc=rcc,
                n_candidates=instance.n_views, seconds=time.perf_counter() - start, lambdas=lambdas, trace=trace)
