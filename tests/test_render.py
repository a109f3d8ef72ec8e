"""Real OSMesa rendering against analytic answers and an Embree ray caster."""

import numpy as np
import pytest
import trimesh

from viewplan import cameras as vc
from viewplan import mesh as vm
from viewplan import shapes, solid
from viewplan.render import IdRenderer


def look(position, target=(0, 0, 0), width=64, height=48, yfov_deg=40.0, up=None):
    p = np.asarray([position], float)
    return vc.make(p, np.asarray([target], float) - p, None if up is None else [up], np.radians(yfov_deg),
                   0.01, 100.0, width, height)


def seen(mesh, cams, i=0):
    with IdRenderer(mesh, cams.width, cams.height) as r:
        return set(np.flatnonzero(r.face_pixels(cams, i)).tolist())


def test_cube_seen_along_an_axis_shows_exactly_its_facing_two_triangles():
    m = vm.builtin("box")
    facing = set(np.flatnonzero(m.face_normals @ [0, 0, 1] > 0.99).tolist())
    assert len(facing) == 2
    assert seen(m, look((0, 0, 5), yfov_deg=30)) == facing


def quad(z, size=1.0):
    s = size / 2
    return trimesh.Trimesh([[-s, -s, z], [s, -s, z], [s, s, z], [-s, s, z]], [[0, 1, 2], [0, 2, 3]], process=False)


def test_a_plane_hidden_behind_a_plane_is_not_seen():
    m = vm.from_trimesh(trimesh.util.concatenate([quad(0.0, 1.0), quad(1.0, 3.0)]))
    assert seen(m, look((0, 0, 4), yfov_deg=20)) == {2, 3}  # the big front quad hides the small one
    assert seen(m, look((0, 0, -4), yfov_deg=20)) == {0, 1, 2, 3}  # from behind both show


def test_inverted_winding_gives_the_same_visibility():
    base = trimesh.creation.icosphere(subdivisions=3)
    m = vm.from_trimesh(base)
    flipped = vm.from_arrays(base.vertices, base.faces[:, ::-1])
    cams = vc.generate("sphere:6", m, 96, 72)
    with IdRenderer(m, 96, 72) as a, IdRenderer(flipped, 96, 72) as b:
        for i in range(len(cams)):
            assert np.array_equal(a.face_pixels(cams, i), b.face_pixels(cams, i))


def embree_ids(mesh, cams, i):
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    origin, dirs = cams.pixel_rays(i)
    tm = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    return RayMeshIntersector(tm).intersects_first(np.tile(origin, (len(dirs), 1)), dirs).reshape(
        cams.height, cams.width)


def pixel_coords(cams, i, points):
    """(n, 2) column/row image coordinates (row 0 at the top) of world points."""
    h = np.c_[points, np.ones(len(points))] @ (cams.projection_matrix(i) @ cams.view_matrix(i)).T
    ndc = h[:, :2] / h[:, 3:]
    return np.c_[(ndc[:, 0] + 1) / 2 * cams.width, (1 - ndc[:, 1]) / 2 * cams.height]


def test_ids_decode_exactly_beyond_16_bits():
    m = vm.from_trimesh(trimesh.creation.icosphere(subdivisions=6))  # 81,920 faces
    assert m.n_faces > 65_536
    cams = vc.generate("sphere:4", m, 320, 240)
    with IdRenderer(m, 320, 240) as r:
        for i in range(len(cams)):
            ids = r.render_ids(cams, i)
            rows, cols = np.nonzero(ids >= 0)
            face = ids[rows, cols]
            assert face.max() < m.n_faces and face.max() > 65_536
            # a blended colour decodes to some unrelated face: every pixel centre must lie in
            # its face's projected bounding box (grown by one pixel for rasterisation rules)
            corners = pixel_coords(cams, i, m.vertices[m.faces[face]].reshape(-1, 3)).reshape(-1, 3, 2)
            x, y = cols + 0.5, rows + 0.5
            assert np.all((corners[:, :, 0].min(1) - 1 <= x) & (x <= corners[:, :, 0].max(1) + 1))
            assert np.all((corners[:, :, 1].min(1) - 1 <= y) & (y <= corners[:, :, 1].max(1) + 1))
            ref = embree_ids(m, cams, i)
            assert np.mean(ids == ref) > 0.99


@pytest.mark.parametrize("name", ["two-boxes", "sphere"])
def test_rendered_face_sets_agree_with_ray_casting(name):
    m = vm.builtin(name)
    cams = vc.generate("sphere:8", m, 160, 120)
    with IdRenderer(m, 160, 120) as r:
        for i in range(len(cams)):
            ours = set(np.flatnonzero(r.face_pixels(cams, i)).tolist())
            ref = embree_ids(m, cams, i)
            theirs = set(np.unique(ref[ref >= 0]).tolist())
            assert len(ours & theirs) / len(ours | theirs) >= 0.99


def test_render_ids_image_is_upright():
    # a quad in the upper half of the image must land in the top rows
    m = vm.from_trimesh(quad(0.0, 1.0).apply_translation([0, 0.6, 0]))
    ids = IdRenderer(m, 40, 40).render_ids(look((0, 0, 3), (0, 0, 0), 40, 40, 60.0, up=(0, 1, 0)), 0)
    rows = np.flatnonzero((ids >= 0).any(axis=1))
    assert rows.max() < 20


def test_orientation_of_closed_open_and_inconsistent_surfaces():
    base = trimesh.creation.icosphere(subdivisions=2)
    assert solid.orientation(vm.from_trimesh(base)) == 1
    assert solid.orientation(vm.from_arrays(base.vertices, base.faces[:, ::-1])) == -1
    assert solid.orientation(vm.from_arrays(base.vertices, base.faces[1:])) == 0  # a hole
    mixed = base.faces.copy()
    mixed[0] = mixed[0, ::-1]
    assert solid.orientation(vm.from_arrays(base.vertices, mixed)) == 0
    assert solid.orientation(vm.from_trimesh(quad(0.0))) == 0
    assert solid.orientation(vm.builtin("two-boxes")) == 1  # three closed boxes, apart


def test_winding_number_and_facing_inside_and_outside():
    m = vm.from_trimesh(trimesh.creation.icosphere(subdivisions=2))
    w = solid.winding_number(np.array([[0, 0, 0], [0.3, -0.2, 0.1], [0.5, 0.5, 0.9], [3, 0, 0]]), m)
    assert np.allclose(w, [1, 1, 0, 0], atol=1e-9)
    inside_box_outside_ball = [0.7, 0.7, 0.7]
    assert list(solid.facing(m, np.array([[0, 0, 0.2], inside_box_outside_ball, [0, 0, 5.0]]))) == [0, 1, 1]
    flipped = vm.from_arrays(m.vertices, m.faces[:, ::-1])
    assert list(solid.facing(flipped, np.array([[0, 0, 0.2], [0, 0, 5.0]]))) == [0, -1]


@pytest.mark.parametrize("inverted", [False, True])
def test_drawing_only_the_faces_that_can_be_nearest_gives_the_same_image(inverted):
    base = shapes.rough_sphere(20_000, seed=3)
    m = vm.from_arrays(base.vertices, base.faces[:, ::-1]) if inverted else base
    cams = vc.generate("sphere:8", m, 160, 120)
    facing = solid.facing(m, cams.position)
    assert set(facing) == {-1 if inverted else 1}
    with IdRenderer(m, 160, 120) as r:
        for i in range(len(cams)):
            both = r.raw_ids(cams, i).copy()
            culled = r.raw_ids(cams, i, int(facing[i]))
            assert (both != culled).mean() < 1e-3  # ties on the rim at most
            assert (culled > 0).sum() > 0.2 * culled.size
    inside = look((0, 0, 0.1), (0, 0, 1), 64, 48)  # from inside, the far side shows: nothing is culled
    assert solid.facing(m, inside.position)[0] == 0
