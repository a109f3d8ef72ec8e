"""Triangulation angles (``--views-per-face K --triangulation-angle MIN,MAX``) against known answers and
against brute force with the angles computed here, from the camera positions alone."""

import itertools
import json

import numpy as np
import pytest
import scipy.sparse as sp
import trimesh

from viewplan import coverage as cov
from viewplan import mesh as vm
from viewplan import methods, pipeline
from viewplan.errors import InvalidInputError
from viewplan.pairs import pairs
from viewplan.planners import meets
from viewplan.spec import JobSpec

from .helpers import random_instance

RANGE = (5.0, 15.0)


def square() -> vm.Mesh:
    """A 1 cm square on z = 0 facing +z, two triangles: every angle at it is the angle at its centre."""
    v = np.array([[-0.005, -0.005, 0], [0.005, -0.005, 0], [0.005, 0.005, 0], [-0.005, 0.005, 0]], float)
    return vm.from_arrays(v, np.array([[0, 1, 2], [0, 2, 3]]), name="square")


def around(degrees, r=10.0) -> np.ndarray:
    """Camera positions at these angles from +z, in the xz plane, ``r`` from the origin."""
    t = np.radians(np.asarray(degrees, dtype=float))
    return np.stack([r * np.sin(t), np.zeros_like(t), r * np.cos(t)], axis=1)


def angle_deg(a, b, at) -> float:
    u, w = a - at, b - at
    return float(np.degrees(np.arccos(np.clip(u @ w / np.linalg.norm(u) / np.linalg.norm(w), -1, 1))))


def in_range(inst: cov.Instance, positions, lo, hi) -> np.ndarray:
    """(F, V, V) bool: the two views meet at the face's centroid at an angle in [lo, hi]."""
    u = positions[None, :, :] - inst.mesh.face_centers[:, None, :]
    u /= np.linalg.norm(u, axis=2, keepdims=True)
    angle = np.degrees(np.arccos(np.clip(np.einsum("fad,fbd->fab", u, u), -1, 1)))
    return (angle >= lo - 1e-9) & (angle <= hi + 1e-9) & ~np.eye(len(positions), dtype=bool)[None]


def covered(inst: cov.Instance, ok: np.ndarray, views, k) -> np.ndarray:
    """(F,) the faces that ``views`` cover: min(k, candidates) of them see it, two of those at an angle
    in range (``ok``, :func:`in_range`)."""
    seen = inst.seen.toarray()
    x = np.zeros(inst.n_views, dtype=bool)
    x[list(views)] = True
    mine = seen & x[:, None]  # (V, F)
    enough = mine.sum(axis=0) >= np.minimum(k, seen.sum(axis=0))
    paired = np.einsum("fab,af,bf->f", ok.astype(np.int64), mine.astype(np.int64), mine.astype(np.int64)) > 0
    return enough & paired


def relative(inst, ok, views, k) -> float:
    """Coverage as this rule defines it: of the faces that some two candidates triangulate."""
    can = covered(inst, ok, range(inst.n_views), k)
    done = covered(inst, ok, views, k)
    areas = inst.mesh.face_areas
    return 1.0 if done[can].all() else areas[done].sum() / areas[can].sum()


def brute_force(inst, ok, rcc, k) -> int:
    for n in range(1, inst.n_views + 1):
        for views in itertools.combinations(range(inst.n_views), n):
            c = relative(inst, ok, views, k)
            if (c >= 1.0) if rcc >= 1 else (c >= rcc - 1e-9):
                return n
    raise AssertionError("no subset covers")


def all_see(mesh, n_views) -> cov.Instance:
    return cov.Instance(mesh, sp.csr_matrix(np.ones((n_views, mesh.n_faces), bool)))


@pytest.mark.parametrize("method", ["greedy", "exact", "best"])
def test_two_views_3_degrees_apart_do_not_triangulate_and_10_degrees_apart_do(method):
    positions = around([0, 3, 10])
    inst = all_see(square(), 3)
    tri = pairs(inst, positions, RANGE)
    ok = in_range(inst, positions, *RANGE)
    assert relative(inst, ok, [0, 1], 2) == 0.0  # the known answers, computed here
    assert relative(inst, ok, [0, 2], 2) == relative(inst, ok, [1, 2], 2) == 1.0
    from viewplan.pairs import coverage

    assert coverage(inst, tri, [0, 1], 2) == 0.0 and coverage(inst, tri, [0, 2], 2) == 1.0
    p = methods.plan(inst, method, 1.0, views_per_face=2, pairs=tri, time_limit=10)
    assert p.n_views == 2 and 2 in p.views and p.coverage == 1.0
    assert p.params["triangulation_angle"] == [5.0, 15.0]
    if method != "greedy":
        assert p.optimal and p.lower_bound == 2


def test_two_candidates_3_degrees_apart_are_a_clear_error_and_10_degrees_apart_a_plan():
    inst = all_see(square(), 2)
    with pytest.raises(InvalidInputError, match="5-15 degrees") as err:
        pairs(inst, around([0, 3]), RANGE)
    assert err.value.field == "triangulation_angle"
    p = methods.plan(inst, "exact", 1.0, views_per_face=2, pairs=pairs(inst, around([0, 10]), RANGE))
    assert sorted(p.views) == [0, 1] and p.coverage == 1.0


def test_a_wide_pair_alone_is_not_enough_past_the_range():
    # 0 and 20 degrees are too far apart; 0, 10 and 20 need the middle view (10 from both)
    inst = all_see(square(), 3)
    p = methods.plan(inst, "exact", 1.0, views_per_face=2, pairs=pairs(inst, around([0, 20, 10]), RANGE))
    assert 2 in p.views and p.n_views == 2


def scattered(seed: int, views: int = 9):
    """A random instance with cameras on a sphere of radius 3 about the icosphere it sees."""
    inst = random_instance(seed, views=views)
    rng = np.random.default_rng(100 + seed)
    d = rng.normal(size=(views, 3))
    return inst, 3.0 * d / np.linalg.norm(d, axis=1, keepdims=True)


@pytest.mark.parametrize("seed", range(4))
@pytest.mark.parametrize("rcc", [1.0, 0.8])
def test_plans_against_brute_force_with_angles_computed_here(seed, rcc):
    inst, positions = scattered(seed)
    lo, hi = 20.0, 70.0
    tri = pairs(inst, positions, (lo, hi))
    ok = in_range(inst, positions, lo, hi)
    opt = brute_force(inst, ok, rcc, 2)
    for method in ("exact", "best"):
        p = methods.plan(inst, method, rcc, views_per_face=2, pairs=tri, time_limit=20)
        assert p.n_views == opt and p.optimal and p.lower_bound == opt, method
        assert meets(relative(inst, ok, p.views, 2), rcc)
    g = methods.plan(inst, "greedy", rcc, views_per_face=2, pairs=tri)
    assert g.n_views >= opt and meets(relative(inst, ok, g.views, 2), rcc)
    assert g.coverage == pytest.approx(relative(inst, ok, g.views, 2))


def test_triangulation_never_needs_fewer_views_and_the_trace_counts_faces_no_pair_reaches():
    inst, positions = scattered(1)
    tri = pairs(inst, positions, (20.0, 70.0))
    plain = methods.plan(inst, "exact", 1.0, views_per_face=2)
    p = methods.plan(inst, "exact", 1.0, views_per_face=2, pairs=tri)
    assert p.n_views >= plain.n_views
    lone = int((inst.coverable & ~tri.has_pair).sum())
    ok = in_range(inst, positions, 20.0, 70.0)
    assert lone == int((~covered(inst, ok, range(inst.n_views), 2) & inst.coverable).sum())
    assert any(f"{lone} faces" in note and "no plan covers them" in note for note in p.trace) == (lone > 0)


@pytest.mark.parametrize("fields", [{"triangulation_angle": (15, 5), "views_per_face": 2},
                                    {"triangulation_angle": (5,), "views_per_face": 2},
                                    {"triangulation_angle": (5, 200), "views_per_face": 2},
                                    {"triangulation_angle": (5, 15)}])
def test_bad_ranges_and_a_single_view_per_face_name_the_field(fields):
    with pytest.raises(InvalidInputError) as err:
        JobSpec(method="exact", **fields)
    assert err.value.field == "triangulation_angle"
    with pytest.raises(InvalidInputError) as err:
        methods.plan(all_see(square(), 2), "greedy", 1.0, pairs=pairs(all_see(square(), 2), around([0, 10]), RANGE))
    assert err.value.field == "triangulation_angle"


def camera_doc(degrees) -> dict:
    return {"cameras": [{"position": p.tolist(), "look_at": [0, 0, 0], "up": [0, 1, 0], "yfov_deg": 20.0}
                        for p in around(degrees)]}


def test_rendered_views_of_a_square_take_a_pair_in_range(tmp_path):
    spec = JobSpec(mesh=square(), cameras=camera_doc([0, 3, 10]), width=64, height=48, method="exact",
                   views_per_face=2, triangulation_angle=RANGE, jobs=1, cache_dir=str(tmp_path))
    doc = pipeline.run(spec).to_dict()
    assert doc["n_views"] == 2 and 2 in doc["views"] and doc["coverage"] == 1.0
    poses = {p["view"]: np.array(p["position"]) for p in doc["view_poses"]}
    a, b = poses.values()
    assert 5 <= angle_deg(a, b, np.zeros(3)) <= 15


def test_the_cli_takes_the_range_and_refuses_a_bad_one_with_exit_2(tmp_path, capsys, monkeypatch):
    from viewplan.cli import main

    monkeypatch.setenv("VIEWPLAN_CACHE_DIR", str(tmp_path / "cache"))
    cams = tmp_path / "cams.json"
    cams.write_text(json.dumps(camera_doc([0, 3, 10])))
    mesh = tmp_path / "square.ply"
    trimesh.Trimesh(square().vertices, square().faces, process=False).export(mesh)
    base = ["plan", str(mesh), "--cameras", str(cams), "--width", "64", "--height", "48", "--jobs", "1",
            "--method", "exact", "--views-per-face", "2", "--json"]
    assert main(base + ["--triangulation-angle", "5,15"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_views"] == 2 and 2 in doc["views"]
    assert main(base + ["--triangulation-angle", "15,5"]) == 2
    err = capsys.readouterr().err
    assert "triangulation_angle" in err and "Traceback" not in err


def test_the_service_carries_the_range():
    from viewplan_proto.v1 import viewplan_pb2 as pb
    from viewplan_server.convert import spec_from_proto, spec_to_proto

    msg = pb.JobSpec(mesh_id="m", method="exact", views_per_face=2, triangulation_angle=[5, 15])
    job = spec_from_proto(msg)
    assert job.spec.triangulation_angle == (5.0, 15.0)
    assert spec_from_proto(spec_to_proto(job)).spec == job.spec
    with pytest.raises(InvalidInputError) as err:
        spec_from_proto(pb.JobSpec(mesh_id="m", method="exact", views_per_face=2, triangulation_angle=[15, 5]))
    assert err.value.field == "spec.triangulation_angle"
