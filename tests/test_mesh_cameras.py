"""Mesh validation and camera geometry."""

import json

import numpy as np
import pytest
import trimesh

from viewplan import cameras as vc
from viewplan import mesh as vm
from viewplan.errors import CameraError, MeshError


def test_load_keeps_face_order_and_flattens_scenes(tmp_path):
    box = trimesh.creation.box()
    other = trimesh.creation.icosphere(subdivisions=1).apply_translation([3, 0, 0])
    for suffix in (".ply", ".obj", ".stl", ".off"):
        path = tmp_path / f"box{suffix}"
        box.export(path)
        m = vm.load(path)
        assert m.n_faces == 12
        assert np.allclose(m.face_areas.sum(), box.area)
    glb = tmp_path / "scene.glb"
    trimesh.Scene([box, other]).export(glb)
    assert vm.load(glb).n_faces == 12 + len(other.faces)


@pytest.mark.parametrize(
    "vertices, faces, match",
    [
        ([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], [[0, 1, 2]], "not finite"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]], "indices"),
        ([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], [[0, 1, 2, 3]], "triangles"),
        (np.zeros((0, 3)), np.zeros((0, 3), int), "empty"),
        ([[0, 0, 0], [1, 0, 0], [2, 0, 0]], [[0, 1, 2]], "degenerate"),
    ],
)
def test_invalid_meshes_raise_typed_errors(vertices, faces, match):
    with pytest.raises(MeshError, match=match):
        vm.from_arrays(vertices, faces)


def test_broken_and_missing_files(tmp_path):
    bad = tmp_path / "broken.ply"
    bad.write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nend_header\n1\n")
    with pytest.raises(MeshError):
        vm.load(bad)
    with pytest.raises(MeshError, match="no such file"):
        vm.load(tmp_path / "missing.obj")
    text = tmp_path / "mesh.txt"
    text.write_text("x")
    with pytest.raises(MeshError, match="unsupported"):
        vm.load(text)


def test_size_limit():
    with pytest.raises(MeshError, match="exceeds"):
        vm.from_arrays(np.eye(3), [[0, 1, 2]] * 5, max_faces=4)


def test_derived_edges_and_hash():
    m = vm.builtin("box")
    assert len(m.edges) == 18 and (m.edge_face_count == 2).all()
    assert m.hash == vm.builtin("box").hash
    assert m.hash != vm.from_arrays(m.vertices * 2, m.faces).hash


@pytest.mark.parametrize("spec", ["sphere:20", "hemisphere:15", "surface:12"])
def test_generators_are_deterministic_and_aim_at_the_mesh(spec):
    m = vm.builtin("two-boxes")
    a, b = vc.generate(spec, m, 64, 48), vc.generate(spec, m, 64, 48)
    assert a.hash == b.hash and len(a) == int(spec.split(":")[1])
    assert np.allclose(np.linalg.norm(a.forward, axis=1), 1) and np.allclose(np.sum(a.forward * a.up, axis=1), 0)
    if spec.startswith("hemisphere"):
        assert (a.position[:, 2] > m.bounding_sphere[0][2]).all()


def test_pixel_rays_hit_pixel_centres():
    cams = vc.generate("sphere:3", vm.builtin("box"), 40, 30)
    for i in range(3):
        origin, dirs = cams.pixel_rays(i)
        points = origin + 2.0 * dirs[[0, 41, 1199]]
        h = np.c_[points, np.ones(3)] @ (cams.projection_matrix(i) @ cams.view_matrix(i)).T
        ndc = h[:, :2] / h[:, 3:]
        px = np.c_[(ndc[:, 0] + 1) / 2 * 40, (1 - ndc[:, 1]) / 2 * 30]
        assert np.allclose(px, [[0.5, 0.5], [1.5, 1.5], [39.5, 29.5]])


def test_camera_json_round_trip_and_errors(tmp_path):
    cams = vc.generate("sphere:5", vm.builtin("box"), 64, 48)
    path = tmp_path / "c.json"
    path.write_text(json.dumps(vc.to_dict(cams)))
    back = vc.load_json(path)
    assert np.allclose(back.position, cams.position) and np.allclose(back.up, cams.up)
    assert vc.generate(str(path), vm.builtin("box")).hash == back.hash
    for doc, match in (({"cameras": []}, "empty"),
                       ({"cameras": [{"position": [0, 0, 1]}]}, r"cameras\[0\]\.forward: needs look_at or forward"),
                       ({"cameras": [{"position": [0, 0, 1], "forward": [0, 0, 0]}]}, "zero")):
        path.write_text(json.dumps(doc))
        with pytest.raises(CameraError, match=match):
            vc.load_json(path)
    for spec in ("sphere:0", "cube:3", "sphere:x"):
        with pytest.raises(CameraError):
            vc.generate(spec, vm.builtin("box"))
