"""Planners against brute force and hand-built instances."""


import numpy as np
import pytest

from viewplan import methods, planners
from viewplan.errors import InvalidInputError
from viewplan.planners import bounds, coverage_of, greedy

from .helpers import brute_force, instance_from_quads, random_instance


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("rcc", [1.0, 0.9])
def test_exact_agrees_with_brute_force(seed, rcc):
    inst = random_instance(seed, views=10)
    p = methods.plan(inst, "exact", rcc)
    assert p.optimal and p.n_views == p.lower_bound == brute_force(inst, rcc)
    assert planners.meets(coverage_of(inst, p.views), rcc)
    assert p.lp_bound <= p.n_views + 1e-9


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("rcc", [0.97, 0.95])
@pytest.mark.parametrize("k", [1, 2])
def test_partial_cover_forces_heavy_classes_and_stays_exact(seed, rcc, k):
    # classes of a few faces outweigh a 3-5% slack: forced, with the classes they imply dropped
    from viewplan.planners import reductions

    inst = random_instance(seed, views=10)
    stats = reductions.reduce(inst, rcc, k=k).stats
    assert stats["forced_rows"] > 0 and stats["rows_covered_with_forced"] > 0
    p = methods.plan(inst, "exact", rcc, views_per_face=k)
    assert p.optimal and p.n_views == p.lower_bound == brute_force(inst, rcc, k)
    assert planners.meets(coverage_of(inst, p.views, k), rcc)


def greedy_trap():
    # quads 0..5; view 0 = {1,2,3,4} is largest, views 1 and 2 split the strip in halves
    return instance_from_quads(6, [[1, 2, 3, 4], [0, 1, 2], [3, 4, 5]])


def test_greedy_picks_the_expected_sequence_and_exact_beats_it():
    inst = greedy_trap()
    g = methods.plan(inst, "greedy", 1.0)
    assert g.views == [0, 1, 2]  # largest first, then the tie between 1 and 2 breaks to the lower index
    e = methods.plan(inst, "exact", 1.0)
    assert e.views == [1, 2] and e.optimal


def test_overlap_rule_and_its_fallback():
    # view 2 is larger than view 1 but disjoint from view 0; NBV must prefer the overlapping view 1
    inst = instance_from_quads(8, [[0, 1, 2], [2, 3], [5, 6, 7]])
    p = methods.plan(inst, "greedy", 1.0)
    assert p.views[:2] == [0, 1]
    tb = methods.plan(inst, "textbook-greedy", 1.0)
    assert tb.views[:2] == [0, 2]
    # quads 4 is seen by nobody; quads 5..7 are only reachable without overlap: the fallback
    assert p.views == [0, 1, 2] and any("no overlapping view" in t for t in p.trace)


def test_a_view_that_adds_nothing_is_never_chosen():
    inst = instance_from_quads(4, [[0, 1], [0], [1], [2, 3]])
    for method in ("greedy", "alternating", "textbook-greedy", "lambda-greedy:2"):
        p = methods.plan(inst, method, 1.0)
        for k in range(1, p.n_views):
            assert coverage_of(inst, p.views[:k + 1]) > coverage_of(inst, p.views[:k])
    assert 1 not in methods.plan(inst, "greedy", 1.0).views


def test_alternating_lambda_sequence():
    inst = random_instance(3, views=10)
    p = methods.plan(inst, "alternating", 1.0)
    assert p.lambdas == [float(k % 2) for k in range(p.n_views)]
    assert [greedy.alternating(k) for k in range(4)] == [0.0, 1.0, 0.0, 1.0]


@pytest.mark.parametrize("method", ["greedy", "alternating", "textbook-greedy", "lambda-greedy:0.5", "exact"])
@pytest.mark.parametrize("rcc", [1.0, 0.95, 0.8])
def test_every_planner_meets_the_rcc(method, rcc):
    for seed in range(3):
        inst = random_instance(seed)
        p = methods.plan(inst, method, rcc)
        assert planners.meets(coverage_of(inst, p.views), rcc)
        assert p.coverage == pytest.approx(coverage_of(inst, p.views))
        assert len(set(p.views)) == len(p.views)


def test_pruning_never_drops_below_rcc_and_removes_redundancy():
    inst = greedy_trap()
    p = methods.plan(inst, "greedy", 1.0, prune_views=True)
    assert p.views == [1, 2]
    for seed in range(5):
        inst = random_instance(seed, views=12)
        for rcc in (1.0, 0.9):
            q = methods.plan(inst, "greedy", rcc, prune_views=True)
            assert planners.meets(coverage_of(inst, q.views), rcc)
            for v in q.views:  # nothing left is removable
                assert not planners.meets(coverage_of(inst, [w for w in q.views if w != v]), rcc)


def literal_prune(inst, views, rcc, k):
    kept = list(views)
    for view in reversed(views):
        trial = [v for v in kept if v != view]
        if trial and planners.meets(coverage_of(inst, trial, k), rcc):
            kept = trial
    return kept


@pytest.mark.parametrize("k", [1, 2])
def test_pruning_drops_what_the_literal_rule_drops(k):
    for seed in range(6):
        inst = random_instance(seed, views=14)
        order = list(np.random.default_rng(seed).permutation(inst.n_views))
        for rcc in (1.0, 0.9, 0.6):
            assert planners.prune(inst, order, rcc, k) == literal_prune(inst, order, rcc, k)


def test_the_counting_bound_on_known_answers_and_under_every_optimum():
    # quads 0-5; views 0 and 1 alone see quads 0 and 5, the rest (1-4) take two of the views 2-4
    inst = instance_from_quads(6, [[0, 1], [5], [1, 2], [3, 4], [2, 3]])
    assert bounds.counting(inst, 1.0) == 4 == brute_force(inst, 1.0)
    even = instance_from_quads(10, [range(0, 4), range(3, 7), range(6, 10), range(0, 2)])
    assert bounds.counting(even, 0.8) == 2  # 8 of 10 quads: two views of 4 are needed, not one
    assert bounds.counting(even, 0.3) == 1
    for seed in range(8):
        inst = random_instance(seed, views=9)
        for rcc in (1.0, 0.95, 0.7):
            assert 1 <= bounds.counting(inst, rcc) <= brute_force(inst, rcc)
        best = methods.plan(inst, "best", 1.0, time_limit=5)
        assert best.lower_bound >= bounds.counting(inst, 1.0)


@pytest.mark.parametrize("rcc", [0.0, 1.5, -1, float("nan"), "x"])
def test_bad_rcc_is_a_clear_error(rcc):
    with pytest.raises(InvalidInputError, match="rcc"):
        methods.plan(random_instance(0), "greedy", rcc)


def test_unknown_method_is_a_clear_error():
    with pytest.raises(InvalidInputError, match="method"):
        methods.plan(random_instance(0), "gredy")
    with pytest.raises(InvalidInputError, match="method"):
        methods.plan(random_instance(0), "lambda-greedy:abc")


def test_exact_reports_bound_under_a_tiny_time_limit():
    inst = random_instance(1, views=12)
    p = methods.plan(inst, "exact", 1.0, time_limit=0.001)
    assert p.lower_bound <= p.n_views
    assert planners.meets(coverage_of(inst, p.views), 1.0)
    assert np.isfinite(p.lp_bound)


def test_multistart_greedy_is_the_best_greedy_rollout_over_starts():
    for seed in range(3):
        inst = random_instance(seed, views=10)
        m = methods.plan(inst, "multistart-greedy", 1.0)
        assert m.n_views <= methods.plan(inst, "greedy", 1.0).n_views
        for start in range(inst.n_views):
            state = inst.state()
            state.add(start)
            assert m.n_views <= len(greedy.run(inst, 1.0, lambda k: 0.0, state=state)[0].chosen)
        assert planners.meets(coverage_of(inst, m.views), 1.0)


@pytest.mark.parametrize("rows", ["lower", "upper"])
def test_the_bound_from_an_lp_s_duals_is_its_optimum_when_solved(rows):
    # min x0 + 2 x1 + x2 with x0 + x1 >= 1.5 and x1 + x2 >= 1 (or both negated as <= rows), x in [0, 1]
    import highspy
    import scipy.sparse as sp

    from viewplan.planners import exact

    sign = 1.0 if rows == "lower" else -1.0
    a = sp.csr_matrix(sign * np.array([[1.0, 1.0, 0.0], [0.0, 1.0, 1.0]]))
    inf = highspy.kHighsInf
    lp = highspy.HighsLp()
    lp.num_col_, lp.num_row_ = 3, 2
    lp.col_cost_, lp.col_lower_, lp.col_upper_ = np.array([1.0, 2.0, 1.0]), np.zeros(3), np.ones(3)
    b = sign * np.array([1.5, 1.0])
    lp.row_lower_, lp.row_upper_ = (b, np.full(2, inf)) if sign > 0 else (np.full(2, -inf), b)
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_ = a.indptr, a.indices, a.data
    lp.a_matrix_.num_col_, lp.a_matrix_.num_row_ = 3, 2
    h = exact._quiet_highs(highspy)
    h.passModel(lp)
    h.run()
    assert h.getInfo().objective_function_value == pytest.approx(2.5)  # x = (1, 0.5, 0.5)
    assert exact._dual_bound(h, lp, a) == pytest.approx(2.5)


def test_solvers_made_in_two_threads_leave_stdout_where_it_was():
    # `best` can start an exact solver in each of its threads; each swaps stdout for stderr while
    # HiGHS prints its banner, and interleaved swaps would leave stdout on stderr (--json lost)
    import os
    import threading

    import highspy

    from viewplan.planners import exact

    before = os.fstat(1)
    workers = [threading.Thread(target=lambda: [exact._quiet_highs(highspy) for _ in range(400)]) for _ in range(2)]
    for w in workers:
        w.start()
    for w in workers:
        w.join()
    after = os.fstat(1)
    assert (after.st_dev, after.st_ino) == (before.st_dev, before.st_ino)
