"""``--method best``: its bound against brute-force optima, never worse than its parts, local search,
the time limit."""


import pytest

from viewplan import methods, planners
from viewplan.planners import best, coverage_of, exact, local
from viewplan.registry import BEAM_WIDTH, METHODS

from .helpers import brute_force, instance_from_quads, random_instance

HEURISTICS = [name for name, m in METHODS.items() if m.kind == "heuristic" and m.argument is None]

pytestmark = pytest.mark.usefixtures("compiled_kernels")  # time limits below are kept after compiling


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("rcc", [1.0, 0.9])
def test_bound_never_exceeds_the_optimum_and_small_instances_are_solved(seed, rcc):
    inst = random_instance(seed, views=11)
    opt = brute_force(inst, rcc)
    p = methods.plan(inst, "best", rcc, time_limit=10)
    assert planners.meets(planners.coverage_of(inst, p.views), rcc)
    assert 1 <= p.lower_bound <= opt <= p.n_views
    assert p.optimal and p.n_views == opt and p.to_dict()["gap"] == 0
    assert p.found_by and p.history[-1][1:] == [p.n_views, p.lower_bound]


@pytest.mark.parametrize("seed", range(4))
def test_best_is_never_worse_than_any_component_alone(seed):
    inst = random_instance(seed + 10, views=14)
    for rcc in (1.0, 0.95):
        p = methods.plan(inst, "best", rcc, time_limit=10)
        alone = [planners.heuristic(inst, m, rcc).n_views for m in HEURISTICS]
        alone.append(len(local.beam(inst, rcc, BEAM_WIDTH, float("inf"))))
        alone.append(methods.plan(inst, "exact", rcc, time_limit=10).n_views)
        assert p.n_views <= min(alone)


def test_two_views_give_way_to_one_that_sees_both():
    inst = instance_from_quads(6, [[0, 1, 2], [3, 4], [5], [3, 4, 5]])
    assert sorted(local.two_for_one(inst, [0, 1, 2], 1.0, float("inf"))) == [0, 3]
    assert local.two_for_one(inst, [0, 3], 1.0, float("inf")) == [0, 3]  # nothing left to merge


def test_beam_search_finds_the_lambda_sequence_greedy_misses():
    inst = random_instance(44, views=12)  # best λ sequence: 3 views; greedy from every start: 4
    assert planners.heuristic(inst, "multistart-greedy", 1.0).n_views == 4
    assert len(local.beam(inst, 1.0, 8, float("inf"))) == 3  # the default width; 6 is not enough
    assert len(local.beam(inst, 1.0, 6, float("inf"))) == 4


def test_time_limit_and_bad_input():
    import time

    inst = random_instance(3, views=16)
    t = time.perf_counter()
    p = methods.plan(inst, "best", 1.0, time_limit=0.5)
    assert time.perf_counter() - t < 0.5 * 1.1 + 0.3 and p.n_views >= p.lower_bound >= 1
    from viewplan.errors import InvalidInputError
    from viewplan.spec import JobSpec

    for bad in ({"time_limit": 0}, {"beam_width": 0}):
        with pytest.raises(InvalidInputError) as err:
            JobSpec(method="best", **bad)
        assert err.value.field == next(iter(bad))


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("rcc", [1.0, 0.85])
def test_two_views_per_face_against_brute_force(seed, rcc):
    inst = random_instance(seed, views=10)
    opt = brute_force(inst, rcc, 2)
    p = methods.plan(inst, "best", rcc, time_limit=10, views_per_face=2)
    assert planners.meets(coverage_of(inst, p.views, 2), rcc) and p.coverage == coverage_of(inst, p.views, 2)
    assert 1 <= p.lower_bound <= opt == p.n_views and p.optimal
    g = methods.plan(inst, "greedy", rcc, views_per_face=2)
    assert planners.meets(coverage_of(inst, g.views, 2), rcc) and g.n_views >= opt
    assert opt >= brute_force(inst, rcc)  # two views per face never need fewer views than one


def test_faces_seen_by_fewer_than_k_candidates_need_all_of_them():
    inst = instance_from_quads(4, [[0, 1], [1, 2, 3], [2, 3], [0]])  # quad 1 is seen by views 0 and 1 only
    p = methods.plan(inst, "exact", 1.0, views_per_face=3)
    assert sorted(p.views) == [0, 1, 2, 3] and coverage_of(inst, p.views, 3) == pytest.approx(1.0)
    assert any("fewer than 3" in note for note in p.trace)
    from viewplan.errors import InvalidInputError

    with pytest.raises(InvalidInputError) as err:
        methods.plan(inst, "td", 1.0, views_per_face=2)
    assert err.value.field == "views_per_face"


def test_greedy_with_two_views_per_face_takes_the_largest_missing_area_each_step():
    # after views 0 and 2 only quad 5 lacks its second view: view 3 adds it, view 1 (4 quads) adds nothing
    inst = instance_from_quads(6, [[0, 1, 2, 3, 4, 5], [0, 1, 2, 3], [0, 1, 2, 3, 4], [4, 5]])
    p = methods.plan(inst, "greedy", 1.0, views_per_face=2)
    assert p.views == [0, 2, 3] and p.coverage == pytest.approx(1.0)


@pytest.mark.parametrize("seed", range(4))
def test_implied_rows_match_brute_force(seed):
    import numpy as np
    import scipy.sparse as sp

    from viewplan.planners.reductions import _dominated_rows

    rng = np.random.default_rng(seed)
    n_cols = 70 + 40 * seed  # more than one 64-bit word
    sets = [frozenset(rng.choice(n_cols, size=rng.integers(1, 9), replace=False).tolist()) for _ in range(400)]
    sets += [frozenset(list(s)[:1]) for s in sets[:20]] + sets[:10]  # subsets of some rows, and duplicates
    rows = sp.csr_matrix((np.ones(sum(map(len, sets)), dtype=bool),
                          np.concatenate([sorted(s) for s in sets]), np.cumsum([0] + [len(s) for s in sets])),
                         shape=(len(sets), n_cols))
    expected = [any(m < s for m in sets) for s in sets]
    assert _dominated_rows(rows, chunk=37).tolist() == expected and any(expected)


@pytest.mark.parametrize("seed", range(4))
def test_branch_and_bound_raises_the_bound_to_the_optimum(seed):
    import time

    import numpy as np

    inst = random_instance(seed + 60, views=12)
    for rcc in (1.0, 0.9):
        opt = brute_force(inst, rcc)
        b = best._Best(time.perf_counter(), None)
        b.offer(planners.heuristic(inst, "greedy", rcc).views, "greedy")
        best.branch_and_bound(inst, rcc, b, float("inf"), np.zeros(1, dtype=np.int64))
        assert b.bound == opt == len(b.views) and b.proven()


def test_the_bound_never_passes_the_plan():
    """At RCC 1 the branch and bound may prove a bound above a plan the float test accepted (one
    that skips a sliver face); the plan still stands, so the bound and its history stop at it."""
    b = best._Best(0.0, None)
    b.bound_at_least(4)
    b.offer([0, 1, 2], "greedy")
    assert b.bound == 3 and b.proven()
    b.bound_at_least(5)
    b.offer([0, 1], "greedy")
    assert b.bound == 2 and all(bound <= n for _, n, bound in b.history)


def test_a_failing_branch_and_bound_leaves_the_other_components_plan(monkeypatch):
    from viewplan.planners import branch

    def broken(*args, **kwargs):
        raise RuntimeError("broken on purpose")

    monkeypatch.setattr(branch, "prepare", broken)
    inst = random_instance(5, views=11)
    p = methods.plan(inst, "best", 1.0, time_limit=5)
    assert p.n_views == brute_force(inst, 1.0) and any("branch and bound failed (RuntimeError)" in t for t in p.trace)


def test_a_search_stalled_far_below_the_plan_asks_the_lp_and_gives_way_to_the_exact_solver():
    import time

    import numpy as np

    # (seed, views, RCC): the LP proves more than the stalled search at k = 3 tries (5 against 3),
    # then it does not (3: the search goes on and finds the optimum itself)
    for (seed, views, rcc), by in (((61, 12, 1.0), "exact"), ((74, 14, 0.97), "branch-and-bound")):
        inst = random_instance(seed, views=views)
        opt = brute_force(inst, rcc)
        exact.solve(inst, rcc, 10, lp_only=True)  # imports and first calls outside the LP's 1 s
        b = best._Best(time.perf_counter(), None)
        b.offer(list(range(views)), "all views")  # FAR_GAP or more above every k the search tries
        assert opt + best.FAR_GAP <= views and opt >= 4  # so a search at k >= 3 runs (k = 1, 2 never stall)
        best.branch_and_bound(inst, rcc, b, time.perf_counter() + 30, np.zeros(1, dtype=np.int64), stall=0.0)
        assert len(b.views) == opt and b.found_by == by and b.proven()
