"""Coverage model against direct recomputation and hand-computed perimeters."""

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh

from viewplan import coverage as cov
from viewplan import mesh as vm


def one_triangle():
    return vm.from_arrays([[0, 0, 0], [3, 0, 0], [0, 4, 0]], [[0, 1, 2]])


def test_perimeter_of_one_triangle():
    m = one_triangle()
    assert cov.boundary_length(m, np.array([True])) == pytest.approx(12.0)
    assert cov.area(m, np.array([True])) == pytest.approx(6.0)


def test_perimeter_of_two_triangles_sharing_an_edge():
    m = vm.from_arrays([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    both = np.array([True, True])
    assert cov.boundary_length(m, both) == pytest.approx(4.0)  # the diagonal is interior
    assert cov.boundary_length(m, np.array([True, False])) == pytest.approx(2 + np.sqrt(2))


def test_closed_mesh_fully_covered_has_no_boundary():
    m = vm.builtin("sphere")
    assert cov.boundary_length(m, np.ones(m.n_faces, bool)) == 0.0
    assert np.isinf(cov.score(cov.area(m, np.ones(m.n_faces, bool)), 0.0, 1.0))


def test_non_manifold_edge_is_boundary_until_all_sides_covered():
    # three triangles on one edge (0, 1)
    m = vm.from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1]], [[0, 1, 2], [0, 1, 3], [0, 1, 4]])
    shared = np.flatnonzero((m.edges == [0, 1]).all(axis=1))[0]
    assert m.edge_face_count[shared] == 3
    assert cov.boundary_edges(m, np.array([True, True, False]))[shared]
    assert not cov.boundary_edges(m, np.array([True, True, True]))[shared]


def test_degenerate_faces_never_count():
    m = vm.from_arrays([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0]], [[0, 1, 2], [0, 1, 3]])
    assert m.degenerate.tolist() == [False, True]
    assert cov.area(m, np.array([True, True])) == pytest.approx(0.5)
    assert m.face_edges[1].tolist() == [-1, -1, -1]


def random_submesh_pairs(seed, n=20):
    rng = np.random.default_rng(seed)
    m = vm.from_trimesh(trimesh.creation.icosphere(subdivisions=2))
    for _ in range(n):
        yield m, rng.random(m.n_faces) < rng.random(), rng.random(m.n_faces) < rng.random()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_union_rule_of_remark1_matches_recomputation(seed):
    for m, x1, x2 in random_submesh_pairs(seed):
        assert np.array_equal(cov.union_boundary(m, x1, x2), cov.boundary_edges(m, x1 | x2))


def test_eq4_as_printed_fails_on_a_split_seam():
    """Why union_boundary corrects eq. 4: two faces split between the parts."""
    m = vm.from_arrays([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], [[0, 1, 2], [0, 2, 3]])
    x1, x2 = np.array([True, False]), np.array([False, True])
    bd1, bd2 = cov.boundary_edges(m, x1), cov.boundary_edges(m, x2)
    ed1, ed2 = cov.edge_covered_counts(m, x1) > 0, cov.edge_covered_counts(m, x2) > 0
    printed = (bd1 & ~ed2) | (bd2 & ~ed1) | (bd1 & bd2)
    truth = cov.boundary_edges(m, x1 | x2)
    assert printed.sum() == truth.sum() + 1
    assert np.array_equal(cov.union_boundary(m, x1, x2), truth)


def random_instance(seed, views=12):
    rng = np.random.default_rng(seed)
    m = vm.from_trimesh(trimesh.creation.icosphere(subdivisions=2))
    seen = np.zeros((views, m.n_faces), bool)
    centers = m.face_centers
    for v in range(views):
        d = rng.normal(size=3)
        seen[v] = centers @ (d / np.linalg.norm(d)) > rng.uniform(0.2, 0.7)
    return cov.Instance(m, sp.csr_matrix(seen)), seen


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_incremental_state_matches_scratch(seed):
    inst, seen = random_instance(seed)
    m = inst.mesh
    state = inst.state()
    order = np.random.default_rng(seed).permutation(inst.n_views)[:6]
    for view in order:
        for v in range(inst.n_views):
            union = state.covered | seen[v]
            assert state.area + state.gain[v] == pytest.approx(cov.area(m, union), abs=1e-9)
            assert state.length + state.delta_length[v] == pytest.approx(cov.boundary_length(m, union), abs=1e-9)
            assert state.overlap[v] == np.sum(state.covered & seen[v])
        state.add(view)
        assert state.length == pytest.approx(cov.boundary_length(m, state.covered), abs=1e-9)
        assert state.area == pytest.approx(cov.area(m, state.covered), abs=1e-9)


@pytest.mark.parametrize("seed", [0, 1])
def test_a_state_without_boundary_keeps_the_same_gains_bit_for_bit(seed):
    inst, seen = random_instance(seed)
    full, lean = inst.state(), inst.state(boundary=False)
    for view in np.random.default_rng(seed).permutation(inst.n_views)[:6]:
        assert np.array_equal(full.union_scores(0.0), lean.union_scores(0.0))
        assert np.array_equal(full.overlap, lean.overlap) and np.array_equal(full.fresh, lean.fresh)
        full.add(view)
        lean.add(view)
        assert full.area == lean.area and np.array_equal(full.covered, lean.covered)
    with pytest.raises(ValueError, match="λ must be 0"):
        lean.union_scores(1.0)


def test_face_views_are_the_transpose():
    inst, seen = random_instance(4)
    indptr, views = inst.face_views
    csc = sp.csc_matrix(seen)
    assert np.array_equal(indptr, csc.indptr) and np.array_equal(views, csc.indices)
    assert views.dtype == np.uint16 and np.array_equal(inst.face_view_counts, seen.sum(axis=0))


def test_union_scores_follow_eq3():
    inst, seen = random_instance(5)
    state = inst.state()
    state.add(0)
    for lam in (0.0, 0.5, 1.0):
        s = state.union_scores(lam)
        for v in range(inst.n_views):
            union = state.covered | seen[v]
            expected = cov.area(inst.mesh, union) / cov.boundary_length(inst.mesh, union) ** lam
            assert s[v] == pytest.approx(expected, rel=1e-9)


def test_union_rule_on_an_open_mesh_with_border_edges():
    rng = np.random.default_rng(7)
    grid = trimesh.creation.box().subdivide().subdivide()
    keep = grid.triangles_center[:, 2] < 0.4  # an open box: border edges around the rim
    m = vm.from_arrays(grid.vertices, grid.faces[keep])
    assert (m.edge_face_count == 1).any()
    for _ in range(20):
        x1, x2 = rng.random(m.n_faces) < 0.4, rng.random(m.n_faces) < 0.4
        assert np.array_equal(cov.union_boundary(m, x1, x2), cov.boundary_edges(m, x1 | x2))


def book(pages: int = 11) -> vm.Mesh:
    """``pages`` triangles sharing one spine edge (a non-manifold edge wider than the per-edge
    masks, MASK_FACES), each page with a second triangle so borders and seams mix."""
    verts = [[0, 0, 0], [0, 0, 1]]
    faces = []
    for k in range(pages):
        a = 2 * np.pi * k / pages
        verts += [[np.cos(a), np.sin(a), 0.5], [2 * np.cos(a), 2 * np.sin(a), 0.7]]
        p, q = 2 + 2 * k, 3 + 2 * k
        faces += [[0, 1, p], [1, q, p]]
    return vm.from_arrays(verts, faces, name="book")


@pytest.mark.parametrize("seed", [0, 1])
def test_incremental_state_on_a_wide_non_manifold_edge(seed):
    from viewplan._kernels import MASK_FACES

    m = book()
    assert m.edge_face_count.max() > MASK_FACES
    rng = np.random.default_rng(seed)
    seen = rng.random((7, m.n_faces)) < 0.35
    inst = cov.Instance(m, sp.csr_matrix(seen))
    state = inst.state()
    for view in rng.permutation(7):
        for v in range(7):
            union = state.covered | seen[v]
            assert state.length + state.delta_length[v] == pytest.approx(cov.boundary_length(m, union), abs=1e-9)
            assert state.area + state.gain[v] == pytest.approx(cov.area(m, union), abs=1e-9)
        state.add(view)
        assert state.length == pytest.approx(cov.boundary_length(m, state.covered), abs=1e-9)


@pytest.mark.parametrize("how", ["copy", "snapshot"])
def test_a_copied_state_goes_on_like_the_original(how):
    inst, _ = random_instance(3)
    a = inst.state()
    a.add(0)
    if how == "copy":
        b = a.copy()
    else:  # loaded over a state that differs in every array
        b = inst.state()
        b.add(3)
        b.load(a.snapshot())
    a.add(1)
    b.add(1)
    for name in ("covered", "gain", "overlap", "fresh", "delta_length", "chosen"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert (a.area, a.length) == (b.area, b.length)
    b.add(2)
    assert not np.array_equal(a.covered, b.covered)  # independent arrays


def test_nbv_ties_do_not_depend_on_the_order_views_were_added():
    """Two boxes have many exact ties (equal-area faces); scaled by 0.3 their areas and lengths are
    not dyadic, so the rounding residue of the incremental sums differs by the order views are
    added. The choice must not (docs/planning.md: lowest index)."""
    import itertools

    from viewplan import cameras as vc
    from viewplan import visibility as vv
    from viewplan.planners import greedy

    boxes = vm.builtin("two-boxes")
    mesh = vm.from_arrays(boxes.vertices * 0.3 + 0.1, boxes.faces, name="two-boxes-scaled")
    vis = vv.compute(mesh, vc.generate("surface:40", mesh, 160, 120), vv.Settings(mode="pixels"), jobs=1)
    inst = cov.Instance(mesh, vis.seen())
    plan = greedy.run(inst, 1.0, lambda k: 0.0)[0].chosen
    tied = complete = 0
    for k in (2, 3, len(plan) - 2, len(plan) - 1):
        chosen = plan[:k]
        picks = set()
        for order in itertools.permutations(chosen) if k <= 4 else [chosen, chosen[::-1], chosen[1:] + chosen[:1]]:
            state = inst.state()
            for v in order:
                state.add(v)
            picks.add(tuple(greedy.nbv(state, lam)[0] for lam in (0.0, 1.0)))
            # candidates that complete the closed surface have L = 0 exactly: f_1 = +inf for all of them
            mask = state.eligible()[0]
            done = np.flatnonzero(mask & (state.area + state.gain >= inst.coverable_area * (1 - 1e-12)))
            if len(done) > 1:
                complete += 1
                assert greedy.nbv(state, 1.0)[0] == done[0]
            scores = state.union_scores(0.0)
            tied += int(np.sum(np.isclose(scores, scores[state.eligible()[0]].max(), rtol=1e-12)) > 1)
        assert len(picks) == 1, (k, picks)
    assert tied > 0 and complete > 0  # the instance really has ties


def test_views_that_close_the_surface_tie_whatever_the_residue():
    """Both last candidates complete a closed sphere (L = 0 for each); the boundary length left
    after adding four views in some order is rounding residue, not boundary (lowest index wins)."""
    import itertools

    from viewplan.planners import greedy

    t = trimesh.creation.icosphere(subdivisions=2)
    m = vm.from_arrays(t.vertices * 0.77, t.faces)
    c = m.face_centers / 0.77
    rng = np.random.default_rng(0)
    cap = c[:, 2] > 0.8
    rows = []
    for _ in range(4):
        d = rng.normal(size=3)
        d[2] = -abs(d[2])
        rows.append((c @ (d / np.linalg.norm(d)) > -0.6) & ~cap)
    rows[0] |= ~cap & ~np.any(rows, axis=0)
    rows += [cap | (c[:, 2] > 0.5), cap | (c[:, 2] > 0.6)]  # views 4 and 5 both finish the cover
    inst = cov.Instance(m, sp.csr_matrix(np.array(rows)))
    for order in itertools.permutations(range(4)):
        state = inst.state()
        for v in order:
            state.add(v)
        assert greedy.nbv(state, 1.0)[0] == 4, order


def test_more_candidates_than_uint16_holds():
    # candidate lists are uint16 up to 65,535 views; past that int32, and views past 65,535 must not wrap
    rng = np.random.default_rng(11)
    m = vm.from_trimesh(trimesh.creation.icosphere(subdivisions=1))
    n_views = 65_600
    d = rng.normal(size=(n_views, 3))
    seen = (m.face_centers @ (d / np.linalg.norm(d, axis=1, keepdims=True)).T).T > rng.uniform(0.3, 0.8, (n_views, 1))
    inst = cov.Instance(m, sp.csr_matrix(seen))
    assert inst.view_index_dtype == np.int32 and inst.edge_candidates[1].dtype == np.int32
    state = inst.state()
    probe = np.r_[0:20, n_views - 40:n_views]  # wrapped indices would land on the first views
    for view in (n_views - 1, 3, n_views - 7):
        state.add(view)
        for v in probe:
            union = state.covered | seen[v]
            assert state.area + state.gain[v] == pytest.approx(cov.area(m, union), abs=1e-9)
            assert state.length + state.delta_length[v] == pytest.approx(cov.boundary_length(m, union), abs=1e-9)
