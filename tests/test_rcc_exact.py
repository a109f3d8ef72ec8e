"""RCC 1 is exact: a plan meets it when it covers every coverable face and not before, however
the areas round; a sliver face no float slack may skip, on a small strip and on a million faces."""

import numpy as np
import pytest

from viewplan import coverage as cov
from viewplan import methods
from viewplan.planners import coverage_of, meets

from .helpers import instance_from_quads


def instance(widths, views) -> cov.Instance:
    """Views as (first quad, last quad) ranges, both included, on a strip of quads of the given widths."""
    return instance_from_quads(len(widths), [range(a, b + 1) for a, b in views], widths)


def test_a_sliver_face_is_covered_at_rcc_1_by_every_method():
    widths = [1.0] * 19 + [1e-12]  # the last quad: 5e-14 of the area, far below any float slack
    inst = instance(widths, [(0, 18), (19, 19), (10, 18)])
    assert coverage_of(inst, [0]) < 1.0 and not meets(coverage_of(inst, [0]), 1.0)
    assert coverage_of(inst, [0, 1]) == 1.0 and meets(coverage_of(inst, [0, 1]), 1.0)
    assert meets(coverage_of(inst, [0]), 0.999)  # below RCC 1 the area decides, within its slack
    for method in ("greedy", "alternating", "textbook-greedy", "multistart-greedy", "exact", "best"):
        p = methods.plan(inst, method, 1.0, time_limit=30)
        assert sorted(p.views) == [0, 1] and p.coverage == 1.0, (method, p.views, p.coverage)
    p = methods.plan(inst, "td", 1.0, episodes=20, seed=0)
    assert sorted(p.views) == [0, 1], p.views


@pytest.mark.slow
def test_greedy_at_rcc_1_on_a_million_faces_stops_at_the_first_full_cover():
    rng = np.random.default_rng(0)
    n = 500_000  # quads: 1,000,000 faces of random widths, so the area sums round
    widths = rng.uniform(0.5, 1.5, n)
    widths[123_456] = 1e-9  # a sliver quad that one view alone sees
    cuts = np.linspace(0, n, 31).astype(int)
    views = [(max(a - 50, 0), min(b + 50, n) - 1) for a, b in zip(cuts[:-1], cuts[1:], strict=True)]
    views = [(a, b) if not a <= 123_456 <= b else (a, 123_455) for a, b in views]
    views += [(123_456, 123_456), (123_457, min(123_457 + 20_000, n - 1))]
    inst = instance(widths, views)
    assert inst.n_coverable == 2 * n
    p = methods.plan(inst, "greedy", 1.0)
    state = cov.CoverState(inst)
    for k, view in enumerate(p.views):
        assert state.n_covered < inst.n_coverable, f"view {k} came after every face was covered"
        state.add(view)
    assert state.n_covered == inst.n_coverable and p.coverage == 1.0 and 30 in p.views
