"""A physical camera and a ground sample distance target, against answers computed without the renderer."""

import itertools

import numpy as np
import pytest

from viewplan import cameras as vc
from viewplan import mesh as vm
from viewplan import optics, pipeline
from viewplan.errors import InvalidInputError
from viewplan.spec import JobSpec

ALTITUDE = 10.0  # metres, one mesh unit each


def strip(length=20.0, width=0.2, cell=0.5) -> vm.Mesh:
    """A flat strip on z = 0 facing up, x in [0, length], in squares of ``cell`` split in two."""
    xs = np.arange(0.0, length + 1e-9, cell)
    ys = np.array([-width / 2, width / 2])
    v = np.array([(x, y, 0.0) for x in xs for y in ys])
    faces = []
    for i in range(len(xs) - 1):
        a, b, c, d = 2 * i, 2 * i + 1, 2 * i + 2, 2 * i + 3
        faces += [(a, c, b), (b, c, d)]
    return vm.from_arrays(v, np.array(faces), name="strip")


def nadir_cameras(xs) -> vc.Cameras:
    pos = np.array([(x, 0.0, ALTITUDE) for x in xs])
    return vc.make(pos, np.tile([0.0, 0.0, -1.0], (len(xs), 1)), np.tile([0.0, 1.0, 0.0], (len(xs), 1)),
                   yfov=np.radians(optics.parse_camera("phantom4pro").yfov_deg), znear=0.1, zfar=100.0,
                   width=320, height=213)


def gsd_mm(cam: optics.Camera, position, centroids) -> np.ndarray:
    """Ground sample distance along the surface at each centroid of the upward strip, from first principles:
    one pixel spans sensor_width / width_px on the sensor; at distance d that is d times it over the focal
    length, and on a surface tilted by the incidence angle 1 / cos(incidence) times more."""
    ray = centroids - position
    d = np.linalg.norm(ray, axis=1)
    cos = np.abs(ray[:, 2]) / d
    return 1000.0 * d * (cam.sensor_width_mm / cam.width_px) / cam.focal_mm / cos


def fewest(sets: list[set], universe: set) -> int:
    """Brute-force minimum set cover size."""
    for k in range(1, len(sets) + 1):
        if any(set().union(*c) >= universe for c in itertools.combinations(sets, k)):
            return k
    raise AssertionError("no cover")


def test_the_preset_s_field_of_view_and_gsd_follow_from_its_published_numbers():
    cam = optics.parse_camera("phantom4pro")
    assert cam.yfov_deg == pytest.approx(np.degrees(2 * np.arctan(0.5 * 13.2 * 3648 / 5472 / 8.8)))
    assert cam.gsd_mm(10.0) == pytest.approx(1000 * 10 * 13.2 / (5472 * 8.8))  # 2.74 mm at 10 m
    assert optics.parse_camera("13.2,8.8,5472,3648") == cam
    spec = JobSpec(camera="phantom4pro", width=300)
    assert spec.height == 200 and spec.yfov_deg == pytest.approx(cam.yfov_deg)


@pytest.mark.parametrize("target", [2.80, 2.90, 3.00, 3.20])
def test_a_gsd_target_needs_the_views_a_brute_force_cover_of_the_resolved_faces_needs(target, tmp_path):
    cam = optics.parse_camera("phantom4pro")
    mesh = strip()
    xs = np.arange(0.0, 20.5, 1.0)
    cams = nadir_cameras(xs)
    centroids = mesh.face_centers
    resolved = [set(np.flatnonzero(gsd_mm(cam, p, centroids) <= target).tolist()) for p in cams.position]
    universe = set(range(mesh.n_faces))
    assert set().union(*resolved) == universe
    expected = fewest(resolved, universe)
    spec = JobSpec(mesh=mesh, cameras=vc.to_dict(cams), width=320, camera="phantom4pro", gsd_mm=target,
                   method="exact", cache_dir=str(tmp_path))
    result = pipeline.run(spec)
    plan = result.plan
    assert plan.n_views == expected and plan.optimal and plan.coverage == 1.0
    seen_by_plan = [np.flatnonzero(gsd_mm(cam, cams.position[v], centroids) <= target) for v in plan.views]
    assert set(np.concatenate(seen_by_plan).tolist()) == universe  # every face resolved by a planned view
    # no face counts as seen where the camera does not resolve it
    seen = result.visibility.seen()
    for v in range(len(cams)):
        faces = seen.indices[seen.indptr[v]:seen.indptr[v + 1]]
        assert np.all(gsd_mm(cam, cams.position[v], centroids[faces]) <= target * (1 + 1e-9))
    assert result.to_dict()["camera"]["gsd_mm"] == target


def test_the_targets_above_give_different_answers():
    # the parametrised targets mean something: each needs a different number of views
    cam = optics.parse_camera("phantom4pro")
    mesh = strip()
    cams = nadir_cameras(np.arange(0.0, 20.5, 1.0))
    answers = []
    for target in (2.80, 2.90, 3.00, 3.20):
        resolved = [set(np.flatnonzero(gsd_mm(cam, p, mesh.face_centers) <= target).tolist()) for p in cams.position]
        answers.append(fewest(resolved, set(range(mesh.n_faces))))
    assert answers == [7, 5, 4, 3], answers


def test_the_cli_takes_a_camera_and_a_gsd(tmp_path, capsys):
    import json

    from viewplan.cli import main

    path = tmp_path / "strip.ply"
    import trimesh

    m = strip()
    trimesh.Trimesh(m.vertices, m.faces).export(path)
    (tmp_path / "cams.json").write_text(json.dumps(vc.to_dict(nadir_cameras(np.arange(0.0, 20.5, 1.0)))))
    assert main(["plan", str(path), "--cameras", str(tmp_path / "cams.json"), "--camera", "phantom4pro",
                 "--gsd", "3.0", "--unit", "1", "--width", "320", "--method", "exact", "--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["n_views"] == 4 and doc["camera"]["gsd_mm"] == 3.0 and doc["camera"]["render"] == [320, 213]


@pytest.mark.parametrize("fields, field", [({"gsd_mm": 3.0}, "gsd_mm"), ({"camera": "potato"}, "camera"),
                                           ({"camera": "1,2,3"}, "camera"), ({"camera": "13.2,8.8,0,10"}, "camera"),
                                           ({"camera": "mavic3", "gsd_mm": -1}, "gsd_mm"),
                                           ({"camera": "mavic3", "gsd_mm": 2, "min_resolution": 5.0}, "gsd_mm"),
                                           ({"metres_per_unit": 0}, "metres_per_unit")])
def test_camera_fields_are_checked(fields, field):
    with pytest.raises(InvalidInputError) as err:
        JobSpec(**fields)
    assert err.value.field == field
