"""The branch and bound over view sets against brute force: k views reach the RCC exactly when some
k-subset does, at full and partial cover."""

import numpy as np
import pytest

from viewplan.planners import branch, coverage_of, meets
from viewplan.planners.branch.lagrange import child_bound, lagrange
from viewplan.planners.branch.order import ratio_order

from .helpers import brute_force, instance_from_quads, random_instance


def assert_no_until(inst, rcc, opt):
    """The search says no for every k below the brute-force optimum and gives a plan of opt distinct
    views that meets the RCC at it."""
    problem = branch.prepare(inst)
    for k in range(1, opt):
        assert branch.search(problem, k, rcc, float("inf")) == (branch.NONE, [])
    status, views = branch.search(problem, opt, rcc, float("inf"))
    assert status == branch.FOUND and len(set(views)) == len(views) == opt and meets(coverage_of(inst, views), rcc)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("rcc", [1.0, 0.93, 0.7])
def test_k_views_are_found_exactly_when_some_k_subset_reaches_the_rcc(seed, rcc):
    inst = random_instance(seed + 100, views=13)
    opt = brute_force(inst, rcc)
    assert_no_until(inst, rcc, opt)


def test_dropped_views_see_a_subset_of_a_kept_one():
    inst = random_instance(3, views=30)
    problem = branch.prepare(inst)
    seen = inst.seen.toarray()
    dropped = set(range(inst.n_views)) - set(problem.views.tolist())
    assert dropped
    for v in dropped:
        assert any((seen[v] <= seen[u]).all() for u in problem.views)


def test_the_plan_may_leave_the_rarest_faces_uncovered():
    # quads 8 and 9 are seen by one view each and together are the 20% the RCC may leave out: the
    # only 3-view plans avoid both, so branching on the views of those two alone would miss them
    inst = instance_from_quads(10, [[0, 1, 2], [3, 4, 5], [6, 7], [8], [9], [0, 3, 6], [1, 4, 7], [2, 5]])
    assert brute_force(inst, 0.8) == 3
    status, views = branch.search(branch.prepare(inst), 3, 0.8, float("inf"))
    assert status == branch.FOUND and meets(coverage_of(inst, views), 0.8)


def test_one_view_that_is_enough_alone_is_a_plan_for_any_k():
    # the only view left, which covers everything: the pair search must not demand a partner
    problem = branch.prepare(instance_from_quads(3, [[0, 1, 2]]))
    for k in (1, 2, 3):
        for rcc in (1.0, 0.9):
            assert branch.search(problem, k, rcc, float("inf")) == (branch.FOUND, [0])


def test_of_two_equal_views_the_lower_index_is_kept():
    inst = instance_from_quads(3, [[0, 1], [2], [0, 1]])
    problem = branch.prepare(inst)
    assert problem.views.tolist() == [0, 1]
    assert branch.search(problem, 2, 1.0, float("inf")) == (branch.FOUND, [0, 1])


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("rcc", [1.0, 0.85])
def test_plans_of_four_or_more_views_on_a_strip(seed, rcc):
    rng = np.random.default_rng(seed)
    views = [list(range(s, min(10, s + int(rng.integers(1, 4))))) for s in rng.integers(0, 10, size=9)]
    views += [[q] for q in range(10) if not any(q in v for v in views)]  # every quad seen
    inst = instance_from_quads(10, views)
    opt = brute_force(inst, rcc)
    assert opt >= 4
    assert_no_until(inst, rcc, opt)


@pytest.mark.parametrize("seed", range(8))
@pytest.mark.parametrize("rcc", [1.0, 0.95, 0.9])
def test_small_overlapping_caps(seed, rcc):
    import scipy.sparse as sp
    import trimesh

    from viewplan import coverage
    from viewplan import mesh as vm

    rng = np.random.default_rng(seed)
    m = vm.from_trimesh(trimesh.creation.icosphere(subdivisions=1))
    dirs = rng.normal(size=(12, 3))
    seen = m.face_centers @ (dirs / np.linalg.norm(dirs, axis=1, keepdims=True)).T > rng.uniform(0.45, 0.75, 12)
    seen[np.arange(m.n_faces), np.argmax(m.face_centers @ dirs.T, axis=1)] = True  # every face seen
    inst = coverage.Instance(m, sp.csr_matrix(seen.T))
    opt = brute_force(inst, rcc)
    assert opt >= 4
    assert_no_until(inst, rcc, opt)


def test_at_full_cover_a_sliver_face_is_not_skipped():
    import scipy.sparse as sp

    from viewplan import coverage
    from viewplan import mesh as vm

    vertices = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [5, 0, 0], [5 + 1e-6, 0, 0], [5, 1e-6, 0]], float)
    m = vm.from_arrays(vertices, np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]]))
    inst = coverage.Instance(m, sp.csr_matrix(np.array([[1, 1, 0], [0, 0, 1]], bool)))
    assert not meets(coverage_of(inst, [0]), 1.0)  # RCC 1 counts faces: no slack lets the sliver go
    assert meets(coverage_of(inst, [0]), 0.99)
    problem = branch.prepare(inst)
    assert branch.search(problem, 1, 1.0, float("inf")) == (branch.NONE, [])
    assert branch.search(problem, 2, 1.0, float("inf")) == (branch.FOUND, [0, 1])
    assert branch.search(problem, 1, 0.99, float("inf")) == (branch.FOUND, [0])


def random_minimal_plan(inst, rcc, views, rng):
    """Views in a random order until the RCC holds, then each dropped (latest first) while it still does."""
    plan = []
    for v in rng.permutation(views):
        plan.append(int(v))
        if meets(coverage_of(inst, plan), rcc):
            break
    for v in list(reversed(plan)):
        if meets(coverage_of(inst, [u for u in plan if u != v]), rcc):
            plan.remove(v)
    return plan


@pytest.mark.parametrize("seed", range(10))
@pytest.mark.parametrize("rcc", [1.0, 0.9])
def test_recover_finds_a_smaller_plan_exactly_when_some_swap_has_one(seed, rcc):
    import itertools

    inst = random_instance(seed + 200, views=14)
    problem = branch.prepare(inst)
    plan = random_minimal_plan(inst, rcc, problem.views, np.random.default_rng(seed))
    seen, areas = inst.seen.toarray(), inst.mesh.face_areas

    def reaches(views):
        return meets(areas[seen[views].any(axis=0)].sum() / inst.coverable_area, rcc)

    for remove in (3, 4):
        expected = len(plan) >= remove and any(
            reaches([v for v in plan if v not in drop] + list(new))
            for drop in itertools.combinations(plan, remove)
            for new in itertools.combinations(range(inst.n_views), remove - 1))
        found = branch.replace_views(problem, plan, rcc, remove, float("inf"))
        assert (found is not None) == expected
        if found is not None:
            assert len(set(found)) == len(found) < len(plan) and meets(coverage_of(inst, found), rcc)


def test_classes_are_taken_by_weight_per_view_not_listed_yet():
    # class 0: view 0, weight 1; class 1: views 1 and 2, weight 10 (0.2 views per unit); class 2:
    # view 1, weight 1, whose view is listed once class 1 is taken (0 new views): 1, 2, then 0
    # (rarest first would take 0 and 2 before 1)
    cv = np.array([0, 1, 3, 4]), np.array([0, 1, 2, 1])
    vc = np.array([0, 1, 3, 4]), np.array([0, 1, 2, 1])
    order = ratio_order(vc[0], vc[1], cv[0], cv[1], np.array([1.0, 10.0, 1.0]), 3)
    assert order.tolist() == [1, 2, 0]


def test_a_search_stops_at_its_deadline_without_reading_a_clock():
    import threading
    import time

    from .helpers import instance_from_quads

    rng = np.random.default_rng(1)
    inst = instance_from_quads(200, [sorted(set(rng.integers(0, 200, size=25).tolist())) for _ in range(100)])
    problem = branch.prepare(inst)
    assert branch.search(problem, 9, 0.9, float("inf")) == (branch.NONE, [])  # 10 views take ~20 s to decide
    stop = np.zeros(1, dtype=np.int64)
    backstop = threading.Timer(10.0, stop.fill, (1,))  # a search that missed its deadline still ends
    backstop.start()
    t = time.perf_counter()
    status, _ = branch.search(problem, 10, 0.9, t + 0.3, stop)
    backstop.cancel()
    assert status == branch.STOPPED and time.perf_counter() - t < 2.0
    stop[0] = 1  # and the caller's flag stops it at once
    assert branch.search(problem, 10, 0.9, float("inf"), stop) == (branch.STOPPED, [])


def jittered_instance(seed):
    """A jittered sphere of 320 faces (areas 3x apart or more) seen by 14 views at random: classes all
    but distinct, so five words of them."""
    import scipy.sparse as sp
    import trimesh

    from viewplan import coverage
    from viewplan import mesh as vm

    rng = np.random.default_rng(seed)
    sphere = trimesh.creation.icosphere(subdivisions=2)
    m = vm.from_arrays(sphere.vertices + rng.normal(scale=0.06, size=sphere.vertices.shape), sphere.faces)
    seen = rng.random((m.n_faces, 14)) < rng.uniform(0.25, 0.45, 14)
    seen[np.arange(m.n_faces), rng.integers(0, 14, m.n_faces)] = True  # every face seen
    return coverage.Instance(m, sp.csr_matrix(seen.T))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("rcc", [0.97, 0.9])
def test_faces_of_unequal_areas_over_several_words(seed, rcc):
    # the pair search prices views by each word's lightest and heaviest weight, which must bound
    # them whatever the mix of areas in a word
    inst = jittered_instance(seed)
    areas = inst.mesh.face_areas
    assert areas.max() > 3 * areas.min() and branch.prepare(inst).bits.shape[1] >= 4
    opt = brute_force(inst, rcc)
    assert opt >= 3
    assert_no_until(inst, rcc, opt)


def _units_one_worker_searches(problem, k, thr):
    """The units a lone worker searches through for k (the search must say no)."""
    whole = branch.Search(problem, k, thr, float("inf"), np.zeros(1, dtype=np.int64))
    whole.work()
    assert whole.result()[0] == branch.NONE
    return np.flatnonzero(whole.claims == -1).tolist()


def _halves(problem, k, thr):
    """Two searches for k, each with every other unit claimed by a worker that does not exist."""
    out = []
    for skip in (0, 1):
        job = branch.Search(problem, k, thr, float("inf"), np.zeros(1, dtype=np.int64))
        job.claims[skip::2] = 99
        job.work()
        out.append((job.result(), job.claims))
    return out


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("rcc", [0.99, 0.97])
def test_two_workers_that_split_the_units_search_the_whole_tree(seed, rcc):
    # a worker searches only the units no other worker claimed: two with complementary claims say
    # no below the optimum and, between them, find a plan at it (both searching some units)
    inst = jittered_instance(seed)
    problem = branch.prepare(inst)
    opt = brute_force(inst, rcc)
    thr = problem.threshold(rcc)
    split = False
    for k in range(4, opt + 1):
        halves = _halves(problem, k, thr)
        split |= all((claims == -1).any() for _, claims in halves)
        found = [out for (status, out), _ in halves if status == branch.FOUND]
        if k < opt:
            assert not found and all(status == branch.NONE for (status, _), _ in halves)
            # the same units, numbered alike: the halves' searched units (marked -1) are the whole's
            searched = np.flatnonzero(halves[0][1] == -1).tolist() + np.flatnonzero(halves[1][1] == -1).tolist()
            assert sorted(searched) == _units_one_worker_searches(problem, k, thr)
        else:
            assert found and meets(coverage_of(inst, problem.views[found[0]].tolist()), rcc)
    assert split


def test_a_second_thread_takes_the_units_the_first_has_not_claimed():
    import threading
    import time

    rng = np.random.default_rng(1)
    inst = instance_from_quads(200, [sorted(set(rng.integers(0, 200, size=25).tolist())) for _ in range(100)])
    problem = branch.prepare(inst)
    job = branch.Search(problem, 12, problem.threshold(0.95), time.perf_counter() + 1.0, np.zeros(1, dtype=np.int64))
    helper = threading.Thread(target=job.work)
    helper.start()
    job.work()
    helper.join()
    assert job.result()[0] == branch.STOPPED  # 12 views take ~13 s to decide on one thread
    assert {1, 2} <= set(np.abs(job.claims).tolist())  # units of both, searched or under way
    assert not job.work()  # no worker joins once the result is out


def test_a_worker_stopped_leaves_the_search_undecided_though_another_said_no():
    inst = jittered_instance(0)
    problem = branch.prepare(inst)
    stop = np.zeros(1, dtype=np.int64)
    job = branch.Search(problem, 4, problem.threshold(0.97), float("inf"), stop)  # 5 views are needed
    job.claims[1::2] = 2  # the second worker's
    assert job.work()
    stop[0] = 1
    assert job.work()  # the second, stopped before it searched its units
    assert job.result()[0] == branch.STOPPED


@pytest.mark.parametrize("seed", range(3))
def test_a_resumed_search_skips_the_units_a_stopped_one_searched_through(seed):
    inst = jittered_instance(seed)
    problem = branch.prepare(inst)
    opt = brute_force(inst, 0.99)
    thr = problem.threshold(0.99)
    for k in range(5, opt + 1):
        first = branch.Search(problem, k, thr, float("inf"), np.zeros(1, dtype=np.int64))
        first.claims[1::2] = 99  # a worker that stopped before its units were done
        first.work()
        status, out = first.result()
        if status == branch.FOUND:
            assert k == opt
            continue
        then = branch.Search(problem, k, thr, float("inf"), np.zeros(1, dtype=np.int64), resume=first)
        then.work()
        status, out = then.result()
        assert status == (branch.FOUND if k == opt else branch.NONE)
        if k < opt:
            searched = np.flatnonzero(first.claims == -1).tolist() + np.flatnonzero(then.claims == -1).tolist()
            assert sorted(searched) == _units_one_worker_searches(problem, k, thr) and len(searched) > 1


def _random_node(seed):
    """Classes x views (as the search's CSR pair), float weights summing to 1, the uncovered
    classes, the excluded views and m, at random."""
    import scipy.sparse as sp

    rng = np.random.default_rng(seed)
    n_rows, n_views = 40, 9
    seen = rng.random((n_rows, n_views)) < 0.3
    seen[np.arange(n_rows), rng.integers(0, n_views, n_rows)] = True  # every class seen
    rows = sp.csr_matrix(seen)
    cols = rows.T.tocsr()
    i64 = np.int64
    csr = (cols.indptr.astype(i64), cols.indices.astype(i64), rows.indptr.astype(i64), rows.indices.astype(i64))
    wf = rng.random(n_rows) ** 3
    wf /= wf.sum()
    uncovered = np.flatnonzero(rng.random(n_rows) < 0.8).astype(i64)
    excluded = (rng.random(n_views) < 0.2).astype(i64)
    return seen, csr, wf, uncovered, excluded, int(rng.integers(2, 5))


def _most_added(seen, wf, uncovered, excluded, m, chosen=()):
    """Brute force: the most weight of ``uncovered`` that m allowed views (besides ``chosen``) add."""
    import itertools

    allowed = [v for v in range(seen.shape[1]) if excluded[v] == 0 and v not in chosen]
    best = 0.0
    for views in itertools.combinations(allowed, min(m, len(allowed))):
        best = max(best, wf[uncovered][seen[uncovered][:, list(chosen) + list(views)].any(axis=1)].sum())
    return best


def _lp_added(seen, wf, uncovered, excluded, m):
    """The LP relaxation of the same: y_r <= sum of x over r's allowed views, sum x <= m."""
    import scipy.optimize as so

    a = seen[uncovered][:, excluded == 0].astype(float)
    n_u, n_a = a.shape
    cost = np.concatenate([np.zeros(n_a), -wf[uncovered]])
    rows = np.vstack([np.hstack([-a, np.eye(n_u)]), np.concatenate([np.ones(n_a), np.zeros(n_u)])])
    res = so.linprog(cost, A_ub=rows, b_ub=np.concatenate([np.zeros(n_u), [m]]), bounds=(0, 1), method="highs")
    return -res.fun


def _bound(csr, wf, uncovered, excluded, m, steps, target, theta):
    n_rows, n_views = len(wf), len(excluded)
    price, best_price, best_theta = np.zeros(n_views), np.zeros(n_views), np.zeros(n_rows)
    f, base = lagrange(theta, uncovered, len(uncovered), wf, excluded, m, steps, target, *csr, price,
                       best_price, best_theta, np.zeros(n_rows, dtype=np.int64), np.zeros(n_rows),
                       np.zeros(m, dtype=np.int64), np.zeros(m))
    return f, base, best_price, best_theta


@pytest.mark.parametrize("seed", range(20))
def test_the_lagrangian_bound_is_the_lp_bound_from_above(seed):
    # weak duality: any prices bound what m views add from above, by no less than the LP relaxation
    # (itself above brute force); aimed just below the LP's value, the steps bring it near
    seen, csr, wf, uncovered, excluded, m = _random_node(seed)
    most, lp = _most_added(seen, wf, uncovered, excluded, m), _lp_added(seen, wf, uncovered, excluded, m)
    rng = np.random.default_rng(seed)
    theta = rng.random(len(wf))
    start, _, _, _ = _bound(csr, wf, uncovered, excluded, m, 1, 0.0, theta.copy())
    p = np.zeros(len(wf))
    p[uncovered] = wf[uncovered] * theta[uncovered]
    prices = (p @ seen)[excluded == 0]
    assert start == pytest.approx((wf[uncovered] - p[uncovered]).sum() + np.sort(prices)[::-1][:m].sum(), abs=1e-12)
    assert start >= lp - 1e-7 and lp >= most - 1e-7  # (HiGHS's tolerance)
    f, base, price, theta = _bound(csr, wf, uncovered, excluded, m, 3000, lp - 0.0002, np.ones(len(wf)))
    assert lp - 1e-7 <= f <= lp + 0.005
    # the best prices returned are the bound's: f = base + the m highest allowed view prices
    allowed = np.flatnonzero(excluded == 0)
    assert f == pytest.approx(base + np.sort(price[allowed])[::-1][:m].sum(), abs=1e-12)
    assert base == pytest.approx((wf[uncovered] * (1 - theta[uncovered])).sum(), abs=1e-12)


@pytest.mark.parametrize("seed", range(20))
def test_a_childs_bound_by_its_parents_prices_is_above_what_its_views_add(seed):
    seen, csr, wf, uncovered, excluded, m = _random_node(seed)
    m = max(m, 3)
    f, base, price, theta = _bound(csr, wf, uncovered, excluded, m, 50, 0.0, np.ones(len(wf)))
    cnt = np.ones(len(wf), dtype=np.int32)
    cnt[uncovered] = 0
    for c in np.flatnonzero(excluded == 0):
        b = child_bound(c, m, base, price, theta, wf, cnt, excluded, *csr, np.zeros(len(excluded)),
                        np.zeros(m, dtype=np.int64), np.zeros(m))
        assert b >= _most_added(seen, wf, uncovered, excluded, m - 1, chosen=(c,)) - 1e-12
        assert b <= f + 1e-12  # never above the node's own
