"""Surface visibility: known answers, tessellation invariance, limits, and the paper's rule kept exactly."""

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from viewplan import cameras as vc
from viewplan import mesh as vm
from viewplan import methods, registry
from viewplan import visibility as vv
from viewplan.coverage import Instance
from viewplan.errors import InvalidInputError

FIXTURE = Path(__file__).parent / "fixtures" / "plans_v0.json"


def blob(subdivisions: int = 0) -> vm.Mesh:
    """A smooth bumpy closed surface (5,120 faces, a few pixels each at 160x120), optionally
    midpoint-subdivided: the same surface in 16x the faces, most of them below a pixel."""
    s = trimesh.creation.icosphere(subdivisions=4)
    v = s.vertices * (1.0 + 0.2 * np.sin(3 * s.vertices[:, [0]]) * np.cos(2 * s.vertices[:, [1]]))
    f = s.faces
    for _ in range(subdivisions):
        v, f = trimesh.remesh.subdivide(v, f)
    return vm.from_arrays(v, f, name=f"blob-{subdivisions}")


def seen_sets(mesh, cams, settings):
    vis = vv.compute(mesh, cams, settings)
    return [set(vis.pixels.indices[vis.pixels.indptr[i]:vis.pixels.indptr[i + 1]].tolist()) for i in range(len(cams))]


@pytest.mark.slow
def test_greedy_plans_do_not_depend_on_the_tessellation():
    coarse, fine = blob(0), blob(2)
    assert fine.n_faces == 16 * coarse.n_faces
    out = {}
    for m in (coarse, fine):
        cams = vc.generate("sphere:100", m, 160, 120)
        vis = vv.compute(m, cams, vv.Settings(mode="surface"), jobs=2)
        inst = Instance(m, vis.seen())
        out[m.name] = (methods.plan(inst, "greedy", 1.0).n_views, inst.coverable_area / m.face_areas.sum())
        # the pixel-ID pairs are the stored entries with pixels > 0: the paper's rule on the same render
        by_pixels = vis.pixels.copy()
        by_pixels.eliminate_zeros()
        out[m.name + " pixels"] = methods.plan(Instance(m, by_pixels.astype(bool)), "greedy", 1.0).n_views
    (n0, a0), (n1, a1) = out["blob-0"], out["blob-2"]
    assert abs(n1 - n0) <= min(2, 0.2 * max(n0, n1)), out
    assert abs(a1 - a0) <= 0.01, out
    assert out["blob-2 pixels"] > 2 * n1, out  # what the surface rule fixes: pixel IDs chase chance views


def test_surface_matrix_holds_the_pixel_matrix():
    m = vm.builtin("two-boxes")
    cams = vc.generate("surface:30", m, 96, 72)
    surface = vv.compute(m, cams, vv.Settings(mode="surface"))
    pixels = vv.compute(m, cams, vv.Settings(mode="pixels"))
    positive = surface.pixels.copy()
    positive.eliminate_zeros()
    assert (positive != pixels.pixels).nnz == 0
    assert surface.pixels.nnz > pixels.pixels.nnz


def wall_scene():
    """A 2 x 2 wall at z = 0 facing +z and a triangle of side 0.004 at z = 0.3 in front of its centre."""
    wall = trimesh.creation.box(extents=(2.0, 2.0, 0.05)).apply_translation([0, 0, -0.025])
    tiny = np.array([[-0.002, -0.001, 0.3], [0.002, -0.001, 0.3], [0.0, 0.002, 0.3]])
    v = np.vstack([wall.vertices, tiny])
    f = np.vstack([wall.faces, [[len(wall.vertices), len(wall.vertices) + 1, len(wall.vertices) + 2]]])
    return vm.from_arrays(v, f, name="wall"), len(f) - 1


def look(positions, target=(0.0, 0.0, 0.0), w=64, h=48):
    pos = np.asarray(positions, float)
    return vc.make(pos, np.asarray(target) - pos, up=np.tile([0.0, 1.0, 0.0], (len(pos), 1)), yfov=np.radians(60),
                   znear=0.01, zfar=100.0, width=w, height=h)


def test_sub_pixel_triangle_in_front_of_a_wall():
    mesh, tiny = wall_scene()
    cams = look([[0.0, 0.05, 3.0], [0.0, 0.05, -3.0]])  # in front; behind the wall
    surface = seen_sets(mesh, cams, vv.Settings(mode="surface"))
    pixels = seen_sets(mesh, cams, vv.Settings(mode="pixels"))
    assert tiny not in pixels[0]  # far below a pixel: the paper's rule misses it by chance
    assert tiny in surface[0]
    assert tiny not in surface[1]  # hidden behind the wall
    # the wall's own back faces are hidden from the front camera, its front faces from the back one
    front = {i for i in range(mesh.n_faces) if mesh.face_normals[i, 2] > 0.9 and mesh.face_centers[i, 2] > -0.01}
    back = {i for i in range(mesh.n_faces) if mesh.face_normals[i, 2] < -0.9}
    assert front <= surface[0] and not (back & surface[0])
    assert back <= surface[1] and not (front & surface[1])


def test_incidence_and_resolution_limits():
    mesh, tiny = wall_scene()
    grazing = look([[0.0, 3.0, 0.35]], target=(0.0, 0.0, 0.3))  # 83 degrees off the tiny face's normal
    assert tiny in seen_sets(mesh, grazing, vv.Settings())[0]
    assert tiny not in seen_sets(mesh, grazing, vv.Settings(max_incidence_deg=80))[0]
    front = look([[0.0, 0.0, 3.3]], target=(0.0, 0.0, 0.3))  # 3 units away, square on
    f_px = 0.5 * 48 / np.tan(np.radians(30))  # 41.6 px focal length -> 13.9 px per unit at distance 3
    assert tiny in seen_sets(mesh, front, vv.Settings(min_resolution=0.9 * f_px / 3))[0]
    assert tiny not in seen_sets(mesh, front, vv.Settings(min_resolution=1.1 * f_px / 3))[0]


def test_pixel_rule_reproduces_the_previous_version():
    """Matrices equal those of commit 57ba680 (tests/fixtures/make_plans_v0.py). Plans equal
    ``views_ties_lowest``, recorded when exact ties started to break to the lowest index
    (docs/planning.md); 57ba680 broke them by rounding residue, so its ``views`` differ on these
    symmetric meshes (two-boxes, step 3 of greedy: views 22 and 30 both add area 18.25)."""
    for case in json.loads(FIXTURE.read_text()):
        mesh = vm.builtin(case["mesh"])
        vis = vv.compute(mesh, vc.generate(case["cameras"], mesh, case["width"], case["height"]),
                         vv.Settings(mode="pixels"))
        assert (vis.pixels.nnz, int(vis.pixels.sum())) == (case["nnz"], case["pixel_sum"]), case
        options = {"episodes": 30, "seed": 0} if case["method"] in registry.AGENTS else {}
        p = methods.plan(Instance(mesh, vis.seen()), case["method"], case["rcc"], time_limit=30, **options)
        assert p.views == case["views_ties_lowest"], case


def test_two_processes_give_the_same_matrix():
    m = vm.builtin("two-boxes")
    cams = vc.generate("sphere:60", m, 96, 72)
    one = vv.compute(m, cams, jobs=1)
    two = vv.compute(m, cams, jobs=2)
    assert vv.resolve_jobs(2, len(cams)) == 2
    assert (one.pixels != two.pixels).nnz == 0 and np.array_equal(one.pixels.indptr, two.pixels.indptr)


@pytest.mark.parametrize("kwargs, field", [
    ({"mode": "bogus"}, "visibility"), ({"min_resolution": 0}, "min_resolution"),
    ({"min_resolution": float("nan")}, "min_resolution"), ({"max_range": -1.0}, "max_range"),
    ({"max_incidence_deg": 95}, "max_incidence_deg"), ({"min_pixels": 0}, "min_pixels"),
])
def test_bad_settings_name_the_field(kwargs, field):
    with pytest.raises(InvalidInputError) as err:
        vv.Settings(**kwargs)
    assert err.value.field == field


def test_bad_jobs():
    with pytest.raises(InvalidInputError) as err:
        vv.resolve_jobs(0, 100)
    assert err.value.field == "jobs"


def test_agrees_with_centroid_ray_casting_on_a_bumpy_surface():
    """Against an independent answer: Embree rays from the camera to every centroid in view."""
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    s = trimesh.creation.icosphere(subdivisions=5)
    v = s.vertices * (1.0 + 0.08 * np.sin(9 * s.vertices[:, [0]]) * np.cos(7 * s.vertices[:, [1]]) *
                      np.sin(8 * s.vertices[:, [2]]))
    m = vm.from_arrays(*trimesh.remesh.subdivide(v, s.faces), name="bumpy")  # 81,920 faces, most below a pixel
    cams = vc.generate("sphere:12", m, 160, 120)
    vis = vv.compute(m, cams, vv.Settings(mode="surface"))
    caster = RayMeshIntersector(trimesh.Trimesh(m.vertices, m.faces, process=False))
    tp = fp = fn = 0
    for i in range(len(cams)):
        rel = m.face_centers - cams.position[i]
        local = rel @ cams.rotation(i)
        depth = -local[:, 2]
        t = np.tan(0.5 * cams.yfov[i])
        inside = (depth > 0) & (np.abs(local[:, 0] / (depth * t * 4 / 3)) < 1) & (np.abs(local[:, 1] / (depth * t)) < 1)
        faces = np.flatnonzero(inside)
        dist = np.linalg.norm(rel[faces], axis=1)
        locs, rays, hit = caster.intersects_location(np.broadcast_to(cams.position[i], (len(faces), 3)),
                                                     rel[faces] / dist[:, None], multiple_hits=False)
        first = np.full(len(faces), np.inf)
        first[rays] = np.linalg.norm(locs - cams.position[i], axis=1)
        truth = set(faces[first >= dist * (1 - 1e-6)].tolist()) | set(faces[rays[hit == faces[rays]]].tolist())
        ours = set(vis.pixels.indices[vis.pixels.indptr[i]:vis.pixels.indptr[i + 1]].tolist())
        tp, fp, fn = tp + len(ours & truth), fp + len(ours - truth), fn + len(truth - ours)
    precision, recall = tp / (tp + fp), tp / (tp + fn)
    assert precision > 0.93 and recall > 0.9, (precision, recall)
