"""The greedy family: NBV (Alg. 1), purely greedy, alternating-λ, fixed λ, textbook greedy."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from ..coverage import SCORE_RTOL, CoverState, Instance
from .record import meets


def nbv(state: CoverState, lam: float, overlap_rule: bool = True) -> tuple[int, bool]:
    """Next best view, Alg. 1: maximise f_λ(f ∪ F) over candidates overlapping F.

    Returns the chosen view (-1 when no candidate adds area) and whether the overlap rule
    had to be dropped because no overlapping candidate adds area. Ties go to the lowest index.
    """
    if overlap_rule:
        mask, fallback = state.eligible()
    else:
        mask, fallback = state.fresh > 0, False
    if not mask.any():
        return -1, False
    scores = np.where(mask, state.union_scores(lam), -np.inf)
    return first_best(scores), fallback


def first_best(scores: np.ndarray) -> int:
    """The lowest index whose score is within :data:`SCORE_RTOL` of the best (all +inf tie)."""
    best = scores.max()
    if np.isinf(best):
        return int(np.argmax(scores == best))
    return int(np.argmax(scores >= best - SCORE_RTOL * abs(best)))


def run(instance: Instance, rcc: float, next_lambda: Callable[[int], float], overlap_rule: bool = True,
        state: CoverState | None = None, deadline: float | None = None) -> tuple[CoverState, list[float], list[str]]:
    """Add NBV(λ_k) views until the RCC is met; λ_k = ``next_lambda(k)`` for step k = 0, 1, ...
    Past ``deadline`` (``time.perf_counter()``) it stops short of the RCC.

    Returns the final state, the λ of every step, and trace notes (fallbacks, stalls).
    """
    state = state or instance.state()
    lambdas, trace = [], []
    while not meets(state.coverage, rcc):
        if deadline is not None and time.perf_counter() > deadline:
            trace.append(f"step {len(state.chosen)}: stopped at the time limit")
            break
        lam = float(next_lambda(len(state.chosen)))
        view, fallback = nbv(state, lam, overlap_rule)
        if view < 0:
            trace.append(f"step {len(state.chosen)}: no candidate adds area; "
                         f"coverage stops at {state.coverage:.6f}")
            break
        if fallback:
            trace.append(f"step {len(state.chosen)}: no overlapping view adds area; "
                         f"took view {view} (disconnected part)")
        state.add(view)
        lambdas.append(lam)
    return state, lambdas, trace


def multistart(instance: Instance, rcc: float, starts, deadline: float | None = None):
    """NBV(0) from each single-view start, in the given order; the shortest run (the first of
    equals) as ``run`` returns it, or None when the deadline (``time.perf_counter()``) came first."""
    best = None
    for view in starts:
        if deadline is not None and time.perf_counter() > deadline:
            break
        state = instance.state(boundary=False)
        state.add(int(view))
        out = run(instance, rcc, lambda k: 0.0, state=state)
        if best is None or len(out[0].chosen) < len(best[0].chosen):
            best = out
    return best


def alternating(step: int, lam: float = 1.0) -> float:
    """The paper's alternating-λ baseline: greedy first, then λ, 0, λ, 0, ..."""
    return lam if step % 2 == 1 else 0.0
