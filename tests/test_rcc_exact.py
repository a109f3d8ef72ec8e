"""RCC 1 is exact: a plan meets it when it covers every coverable face and not before, however
the areas round; a sliver face no float slack may skip, on a small strip and on a million faces."""

import numpy as np
import pytest
import scipy.sparse as sp

from viewplan import coverage as cov
from viewplan import mesh as vm
from viewplan import methods
from viewplan.planners import coverage_of, meets


def strip_of(widths) -> vm.Mesh:
    """A 1-high strip of quads of the given widths, two triangles each, left to right."""
    x = np.concatenate([[0.0], np.cumsum(widths)])
    n = len(widths)
    verts = np.stack([np.repeat(x, 2), np.tile([0.0, 1.0], n + 1), np.zeros(2 * (n + 1))], axis=1)
    a = 2 * np.arange(n)
    faces = np.concatenate([np.stack([a, a + 2, a + 3], axis=1), np.stack([a, a + 3, a + 1], axis=1)])
    order = np.argsort(np.concatenate([2 * np.arange(n), 2 * np.arange(n) + 1]), kind="stable")
    return vm.from_arrays(verts, faces[order], name="strip")


def instance(widths, views) -> cov.Instance:
    """Views as (first quad, last quad) ranges, both included."""
    m = strip_of(widths)
    rows, cols = [], []
    for v, (a, b) in enumerate(views):
        quads = np.arange(a, b + 1)
        cols.append(np.sort(np.concatenate([2 * quads, 2 * quads + 1])))
        rows.append(np.full(2 * len(quads), v))
    data = np.ones(sum(len(c) for c in cols), bool)
    return cov.Instance(m, sp.csr_matrix((data, (np.concatenate(rows), np.concatenate(cols))),
                                         shape=(len(views), m.n_faces)))


def test_a_sliver_face_is_covered_at_rcc_1_by_every_method():
    widths = [1.0] * 19 + [1e-12]  # the last quad: 5e-14 of the area, far below any float slack
    inst = instance(widths, [(0, 18), (19, 19), (10, 18)])
    assert coverage_of(inst, [0]) < 1.0 and not meets(coverage_of(inst, [0]), 1.0)
    assert coverage_of(inst, [0, 1]) == 1.0 and meets(coverage_of(inst, [0, 1]), 1.0)
    assert meets(coverage_of(inst, [0]), 0.999)  # below RCC 1 the area decides, as before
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
