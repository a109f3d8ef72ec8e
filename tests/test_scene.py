"""The scene frame: up by file convention, a ground, the candidates a drone can take, orbit rings."""

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from viewplan import cameras as vc
from viewplan import mesh as vm
from viewplan import pipeline, scene
from viewplan.cli import main
from viewplan.errors import InvalidInputError
from viewplan.spec import JobSpec


def tower_file(folder, up_axis: int = 1, suffix: str = ".obj"):
    """:func:`tower` written to ``folder/tower.SUFFIX``."""
    path = folder / f"tower{suffix}"
    m = tower(up_axis)
    trimesh.Trimesh(m.vertices, m.faces).export(path)
    return path


def tower(up_axis: int = 1) -> vm.Mesh:
    """A 1 x 3 x 1 box standing on the ground (height 0 to 3) along axis ``up_axis``."""
    extents = [1.0, 1.0, 1.0]
    extents[up_axis] = 3.0
    box = trimesh.creation.box(extents=extents).subdivide()
    box.vertices[:, up_axis] += 1.5
    return vm.from_arrays(box.vertices, box.faces, name="tower")


@pytest.mark.parametrize("suffix, up", [(".obj", "+y"), (".glb", "+y"), (".gltf", "+y"), (".ply", "+z"),
                                        (".stl", "+z"), (None, "+z")])
def test_up_follows_the_file_convention_unless_given(suffix, up):
    m = tower()
    f = scene.frame(m, source=None if suffix is None else f"part{suffix}")
    assert f.up == up and (suffix is None or suffix in f.up_source)
    assert scene.frame(m, "-x", source="part.obj").up == "-x"


def test_a_hemisphere_is_the_half_above_the_centre_along_up():
    m = tower(up_axis=1)
    center = m.bounding_sphere[0]
    for axis, up in ((1, (0.0, 1.0, 0.0)), (2, (0.0, 0.0, 1.0))):
        cams = vc.generate("hemisphere:40", m, 64, 48, up=up)
        assert len(cams) == 40 and np.all(cams.position[:, axis] > center[axis])


def test_candidates_below_the_floor_or_past_the_gimbal_are_dropped_and_counted(tmp_path):
    path = tower_file(tmp_path)
    all_cams = vc.generate("sphere:60", tower(up_axis=1), 64, 48, up=(0.0, 1.0, 0.0))
    height, pitch = all_cams.position[:, 1], scene.pitch_deg(all_cams.forward, np.array([0.0, 1.0, 0.0]))
    low = height < -1.5 + 0.25
    steep = ~low & (pitch > 30.0 + 1e-9)
    assert low.any() and steep.any()  # the test means something: both rules drop candidates here
    spec = JobSpec(mesh=str(path), cameras="sphere:60", width=64, height=48, ground=-1.5, min_altitude=0.25,
                   cache_dir=str(tmp_path / "cache"))
    result = pipeline.run(spec)
    s = result.scene
    assert (s["up"], s["ground"], s["gimbal_pitch"]) == ("+y", -1.5, [-90.0, 30.0])
    assert s["dropped"] == {"below_min_altitude": int(low.sum()), "gimbal_pitch": int(steep.sum())}
    kept = result.visibility.cameras
    assert len(kept) == 60 - low.sum() - steep.sum() and np.all(kept.position[:, 1] >= -1.25)
    assert np.all(scene.pitch_deg(kept.forward, np.array([0.0, 1.0, 0.0])) <= 30.0 + 1e-9)
    assert result.to_dict()["scene"]["dropped"] == s["dropped"]
    # without a ground nothing is dropped: the paper's object in free space
    free = pipeline.run(spec.replace(ground=None))
    assert len(free.visibility.cameras) == 60 and free.scene["dropped"] == {}


def test_orbit_rings_fly_above_the_floor_level_or_looking_down_and_upright():
    m = tower(up_axis=2)
    center, radius = m.bounding_sphere
    cams = vc.generate("orbit:3x8", m, 64, 48, up=(0.0, 0.0, 1.0), floor=2.0)
    assert len(cams) == 24 and vc.parse_generator("orbit:3x8") == ("orbit", 24)
    assert np.all(cams.position[:, 2] >= 2.0 - 1e-9)
    heights = np.round(cams.position[:, 2], 6)
    assert len(np.unique(heights)) == 3 and all(np.sum(heights == h) == 8 for h in np.unique(heights))
    assert np.all(scene.pitch_deg(cams.forward, np.array([0.0, 0.0, 1.0])) <= 1e-9)  # never up at the sky
    assert np.all(cams.up[:, 2] > 0)  # images upright
    dist = np.linalg.norm(cams.position - center, axis=1)
    assert np.allclose(dist, dist[0]) and dist[0] > radius
    # every view looks at the centre
    to_center = (center - cams.position) / dist[:, None]
    assert np.allclose(np.sum(to_center * cams.forward, axis=1), 1.0)


def test_the_cli_plans_an_orbit_over_the_ground_and_says_what_it_dropped(tmp_path, capsys):
    path = tower_file(tmp_path)
    args = ["plan", str(path), "--cameras", "orbit:2x10", "--width", "64", "--height", "48", "--ground", "auto",
            "--min-altitude", "0.5", "--gimbal-pitch", "-90,30", "--rcc", "0.9", "--jobs", "1"]
    assert main(args) == 0
    out = capsys.readouterr().out
    assert "scene: up +y (the .obj convention), ground 0, min altitude 0.5, gimbal pitch -90..30" in out
    assert main(args + ["--json"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc["scene"]["dropped"] == {"below_min_altitude": 0, "gimbal_pitch": 0} and doc["n_views"] > 0


def test_a_scene_that_leaves_no_candidate_is_a_clear_error(tmp_path):
    spec = JobSpec(mesh=tower(), cameras="sphere:20", width=32, height=24, ground=100.0,
                   cache_dir=str(tmp_path))
    with pytest.raises(InvalidInputError, match="20 below min altitude") as err:  # all under a ground at 100
        pipeline.run(spec)
    assert err.value.field == "cameras"


@pytest.mark.parametrize("field, value", [("up", "y"), ("ground", "high"), ("ground", True), ("ground", float("nan")),
                                          ("min_altitude", -1.0), ("gimbal_pitch", (10.0, -10.0)),
                                          ("gimbal_pitch", (-95.0, 0.0)), ("gimbal_pitch", (1.0,))])
def test_scene_fields_are_checked(field, value):
    with pytest.raises(InvalidInputError) as err:
        JobSpec(**{field: value})
    assert err.value.field == field


def test_the_service_carries_the_scene_fields():
    from viewplan_proto.v1 import viewplan_pb2 as pb
    from viewplan_server.convert import spec_from_proto, spec_to_proto

    msg = pb.JobSpec(mesh_id="m", up="+y", ground="2.5", min_altitude=1.0, gimbal_pitch=[-80, 10],
                     cameras=pb.CameraSpec(generator="orbit:2x6"))
    job = spec_from_proto(msg)
    assert (job.spec.up, job.spec.ground, job.spec.min_altitude, job.spec.gimbal_pitch, job.spec.cameras) == \
        ("+y", 2.5, 1.0, (-80.0, 10.0), "orbit:2x6")
    assert spec_from_proto(spec_to_proto(job)).spec == job.spec
    assert spec_from_proto(pb.JobSpec(mesh_id="m", ground="auto")).spec.ground == "auto"
    with pytest.raises(InvalidInputError) as err:
        spec_from_proto(pb.JobSpec(mesh_id="m", up="sideways"))
    assert err.value.field == "spec.up"


def test_waypoints_take_their_axes_from_the_plan_s_scene(tmp_path):
    from viewplan import waypoints

    path = tower_file(tmp_path)
    plan = pipeline.run(JobSpec(mesh=str(path), cameras="orbit:2x8", width=64, height=48, ground="auto",
                                rcc=0.9, cache_dir=str(tmp_path / "cache"))).to_dict()
    assert plan["scene"]["up"] == "+y" and waypoints.axes_of(plan, None) == "EUS"
    wps = waypoints.waypoints(plan)
    views = [w for w in wps if w["kind"] == "view"]
    assert views and all(w["pitch_deg"] <= 1e-9 for w in views)  # level or down: the mesh's +y is up
    for up, axes in waypoints.AXES_FOR_UP.items():  # up maps to up, and the frame stays right-handed
        a = waypoints.axes_matrix(axes)
        assert np.allclose(a @ np.array(scene.AXES[up]), [0, 0, 1]) and np.isclose(np.linalg.det(a), 1.0)


def test_surface_distances_are_exact_on_a_box():
    from viewplan.clearance import surface_distance

    box = trimesh.creation.box(extents=(1.0, 1.0, 1.0)).subdivide()
    m = vm.from_arrays(box.vertices, box.faces)
    p = np.random.default_rng(0).uniform(-2, 2, (3000, 3))
    q = np.abs(p) - 0.5  # analytic distance to the surface of [-0.5, 0.5]^3, inside and out
    expected = np.where(q.max(axis=1) > 0, np.linalg.norm(np.maximum(q, 0), axis=1), -q.max(axis=1))
    assert np.allclose(surface_distance(p, m), expected, atol=1e-12)


def test_the_nearest_face_is_found_beyond_the_nearest_centroids():
    from viewplan.clearance import surface_distance

    # a point 0.5 above a big triangle whose centroid is far away, and 1.5 below 12 tiny triangles
    # whose centroids are all nearer than the big one's: the answer comes from the second stage
    big = [(-10.0, -10.0, 0.0), (10.0, -10.0, 0.0), (0.0, 10.0, 0.0)]
    tiny = [[(x, 5.0 + y, 2.0), (x + 0.01, 5.0 + y, 2.0), (x, 5.01 + y, 2.0)]
            for x in np.linspace(-0.3, 0.3, 4) for y in np.linspace(-0.3, 0.3, 3)]
    v = np.array([big, *tiny]).reshape(-1, 3)
    m = vm.from_arrays(v, np.arange(len(v)).reshape(-1, 3))
    assert surface_distance([(0.0, 5.0, 0.5)], m) == pytest.approx([0.5], abs=1e-12)


def test_candidates_near_the_surface_are_dropped_and_legs_report_their_clearance(tmp_path):
    from viewplan.clearance import surface_distance

    m = tower(up_axis=2)  # x and y in [-0.5, 0.5], z in [0, 3]
    standoff = [0.3, 0.5, 1.0, 2.0, 0.4, 1.5, 1.0, 2.5]
    side = [(1, 0), (1, 0), (1, 0), (1, 0), (-1, 0), (-1, 0), (0, 1), (0, -1)]
    pos = np.array([(sx * (0.5 + d), sy * (0.5 + d), 1.5) for (sx, sy), d in zip(side, standoff, strict=True)])
    every = vc.make(pos, -pos * [1, 1, 0] / np.linalg.norm(pos[:, :2], axis=1)[:, None], yfov=np.radians(60),
                    znear=0.01, zfar=20.0, width=48, height=36)
    spec = JobSpec(mesh=m, cameras=every, width=48, height=36, min_clearance=0.6, tour_margin=-1.2, rcc=0.6,
                   tour=True, cache_dir=str(tmp_path))  # a sphere inside the tower: legs may graze it
    near = surface_distance(every.position, m) < 0.6
    assert np.allclose(surface_distance(every.position, m), standoff) and near.sum() == 3
    result = pipeline.run(spec)
    assert result.scene["dropped"] == {"clearance": int(near.sum())}
    assert np.all(surface_distance(result.visibility.cameras.position, m) >= 0.6)
    d = result.to_dict()
    for leg in d["legs"]:  # each leg's exact nearest approach, against trimesh on points 0.005 apart
        sampled = independent_distance(dense(leg["path"], 0.005), m).min()
        assert sampled - 0.005 <= leg["clearance"] <= sampled + 1e-9 and leg["clearance"] >= 0.6 - 1e-9


def independent_distance(points, m: vm.Mesh) -> np.ndarray:
    """Distance to the surface by trimesh's closest-point query, and negative inside the solid."""
    tm = trimesh.Trimesh(m.vertices, m.faces, process=False)
    _, dist, _ = trimesh.proximity.closest_point(tm, points)
    return np.where(tm.contains(points), -dist, dist)


def dense(path, step) -> np.ndarray:
    path = np.asarray(path, float)
    return np.concatenate([a + (b - a) * np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) / step) + 2))[:, None]
                           for a, b in zip(path[:-1], path[1:], strict=True)])


def test_the_service_plans_in_the_scene_frame_of_the_uploaded_file(tmp_path):
    import viewplan_client as vcl

    from .serving import InProcess

    path = tower_file(tmp_path)
    s = InProcess(tmp_path / "data", workers=1)
    try:
        with vcl.Client(s.address) as c:
            job = c.create_job(c.upload_mesh(path), cameras="sphere:30", width=48, height=36, ground="auto",
                               min_altitude=0.5, gimbal_pitch=(-90, 20), min_clearance=0.2, rcc=0.9)
            assert c.wait(job, timeout=120)["state"] == "succeeded"
            result = c.result(job)
    finally:
        s.stop()
    scene_doc = result["scene"]
    assert (scene_doc["up"], scene_doc["up_source"]) == ("+y", "the .obj convention")  # the upload's file name
    assert scene_doc["gimbal_pitch"] == [-90.0, 20.0] and scene_doc["min_clearance"] == 0.2
    assert sum(scene_doc["dropped"].values()) + result["n_candidates"] == 30
    assert all(p["position"][1] >= 0.5 - 1e-9 for p in result["view_poses"])


def tower_mission(tmp_path) -> tuple[JobSpec, dict]:
    """A tour of orbit views over the tower, which stands on the ground at height 0 along +y."""
    spec = JobSpec(mesh=str(tower_file(tmp_path)), cameras="orbit:2x8", width=48, height=36, ground="auto",
                   rcc=0.95, min_clearance=0.3, tour_start=(4.0, 0.0, 0.0), cache_dir=str(tmp_path / "cache"))
    return spec, pipeline.run(spec).to_dict()


def test_a_litchi_mission_flies_the_views_above_the_take_off_point(tmp_path):
    import csv

    from viewplan import waypoints

    spec, plan = tower_mission(tmp_path)
    files = waypoints.write(plan, "litchi", tmp_path / "mission.csv", origin=(47.0, 8.0, 400.0))
    rows = list(csv.reader(open(files[0])))
    header = rows[0]
    assert header[:8] == ["latitude", "longitude", "altitude(m)", "heading(deg)", "curvesize(m)", "rotationdir",
                          "gimbalmode", "gimbalpitchangle"]
    assert header[8:38] == [f"action{p}{k}" for k in range(1, 16) for p in ("type", "param")]
    assert header[38:] == ["altitudemode", "speed(m/s)", "poi_latitude", "poi_longitude", "poi_altitude(m)",
                           "poi_altitudemode", "photo_timeinterval", "photo_distinterval"]
    body = rows[1:]
    assert all(len(r) == len(header) for r in body)
    photos = [r for r in body if "1" in r[8:38:2]]
    # at each view: turn to its heading, tilt the gimbal, stay, the photo, stay
    assert all([r[k] for k in range(8, 18, 2)] == ["4", "5", "0", "1", "0"] for r in photos)
    assert all(float(r[9]) == pytest.approx(float(r[3]), abs=0.01) and float(r[11]) == float(r[7]) for r in photos)
    assert len(photos) == plan["n_views"]
    # altitude above take-off: the take-off point is on the ground plane's height 0 here, so each
    # view's altitude is its height along +y (metres per unit 1)
    wps = [w for w in waypoints.waypoints(plan) if w["kind"] == "view"]
    assert [float(r[2]) for r in photos] == pytest.approx([w["position"][1] - 0.0 for w in wps], abs=0.01)
    assert all(-90 <= float(r[7]) <= 30 for r in body) and all(r[38] == "0" for r in body)
    # a plan in free space may pitch past Litchi's gimbal: refused, not clipped
    free = pipeline.run(spec.replace(ground=None, cameras="sphere:30", tour_start=None, tour=True)).to_dict()
    assert any(w["pitch_deg"] > 30 for w in waypoints.waypoints(free) if w["kind"] == "view")
    with pytest.raises(InvalidInputError, match="Litchi"):
        waypoints.write(free, "litchi", tmp_path / "free.csv", origin=(47.0, 8.0, 400.0))


def test_transforms_json_holds_each_view_s_camera_to_world_in_the_nerfstudio_convention(tmp_path):
    import json

    from viewplan import waypoints

    m = tower(up_axis=2)
    plan = pipeline.run(JobSpec(mesh=m, cameras="sphere:20", width=64, height=48, camera="mavic3", rcc=0.9,
                                cache_dir=str(tmp_path / "cache"))).to_dict()
    out = waypoints.write(plan, "transforms", tmp_path / "transforms.json", unit_m=2.0)[0]
    doc = json.loads(out.read_text())
    assert (doc["w"], doc["h"]) == (5280, 3956) and doc["camera_model"] == "OPENCV"
    yfov = np.radians(plan["camera"]["yfov_deg"])
    assert doc["fl_y"] == pytest.approx(0.5 * 3956 / np.tan(yfov / 2))
    assert sorted(f["view"] for f in doc["frames"]) == sorted(plan["views"])
    poses = {p["view"]: p for p in plan["view_poses"]}
    for f in doc["frames"]:
        c2w = np.array(f["transform_matrix"])
        r = c2w[:3, :3]
        assert np.allclose(r.T @ r, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(r), 1.0)
        assert np.allclose(-r[:, 2], poses[f["view"]]["forward"])  # looks down its -z
        assert np.allclose(c2w[:3, 3], 2.0 * np.array(poses[f["view"]]["position"]))  # metres
        # the object's centre is in front of the camera: negative z in camera coordinates
        centre = np.linalg.inv(c2w) @ np.append(2.0 * np.array(plan["object"]["center"]), 1.0)
        assert centre[2] < 0


def test_a_dji_wpml_mission_holds_the_views_above_the_take_off_point(tmp_path):
    import xml.etree.ElementTree as ET
    import zipfile

    from viewplan import waypoints

    spec, plan = tower_mission(tmp_path)
    files = waypoints.write(plan, "wpml", tmp_path / "mission.kmz", origin=(47.0, 8.0, 400.0))
    ns = {"kml": "http://www.opengis.net/kml/2.2", "wpml": waypoints.WPML_NS}
    with zipfile.ZipFile(files[0]) as z:
        assert sorted(z.namelist()) == ["wpmz/template.kml", "wpmz/waylines.wpml"]
        template, waylines = (ET.fromstring(z.read(f"wpmz/{n}")) for n in ("template.kml", "waylines.wpml"))
    folder = waylines.find("kml:Document/kml:Folder", ns)
    assert folder.findtext("wpml:executeHeightMode", namespaces=ns) == "relativeToStartPoint"
    marks = folder.findall("kml:Placemark", ns)
    wps = [w for w in waypoints.waypoints(plan) if w["kind"] in ("view", "transit")]
    assert len(marks) == len(wps) == len(template.findall("kml:Document/kml:Folder/kml:Placemark", ns))
    assert [int(m.findtext("wpml:index", namespaces=ns)) for m in marks] == list(range(len(marks)))
    # heights above the take-off point, which stands on the ground (height 0 along +y here)
    heights = [float(m.findtext("wpml:executeHeight", namespaces=ns)) for m in marks]
    assert heights == pytest.approx([w["position"][1] for w in wps], abs=0.01)
    lon, lat = (float(x) for x in marks[0].findtext("kml:Point/kml:coordinates", namespaces=ns).split(","))
    assert abs(lat - 47.0) < 0.01 and abs(lon - 8.0) < 0.01  # longitude first, as KML has it
    photos = waylines.findall(".//wpml:action[wpml:actionActuatorFunc='takePhoto']", ns)
    pitches = [float(e.text) for e in waylines.iter(f"{{{waypoints.WPML_NS}}}gimbalPitchRotateAngle")]
    assert len(photos) == len(pitches) == plan["n_views"] and all(-90 <= p <= 30 for p in pitches)
    free = pipeline.run(spec.replace(ground=None, cameras="sphere:30", tour_start=None, tour=True)).to_dict()
    with pytest.raises(InvalidInputError, match="DJI"):
        waypoints.write(free, "wpml", tmp_path / "free.kmz", origin=(47.0, 8.0, 400.0))


BUNNY = Path(__file__).resolve().parents[2] / "shared" / "meshes" / "bunny.ply"


@pytest.mark.skipif(not BUNNY.exists(), reason="needs ../shared/meshes/bunny.ply")
def test_the_flight_docs_bunny_on_its_ground_keeps_the_gimbal_the_floor_and_the_clearance(tmp_path):
    from pymavlink import mavutil, mavwp

    from viewplan import waypoints

    clearance = 0.01
    spec = JobSpec(mesh=str(BUNNY), cameras="sphere:100", width=320, height=240, rcc=0.99, up="+y", ground="auto",
                   gimbal_pitch=(-90, 30), min_clearance=clearance, tour_start=(0.3, 0.04, 0.3), tour_margin=0.02,
                   max_flight_length=1.6, cache_dir=str(tmp_path / "cache"))
    result = pipeline.run(spec)
    d = result.to_dict()
    m = result.visibility.mesh
    floor = float(m.vertices[:, 1].min())
    poses = d["view_poses"]
    assert d["coverage"] >= 0.99 and d["scene"]["ground"] == pytest.approx(floor)
    assert all(p["position"][1] >= floor for p in poses)  # none below the ground
    pitch = [np.degrees(np.arcsin(np.clip(p["forward"][1], -1, 1))) for p in poses]
    assert all(-90 - 1e-9 <= x <= 30 + 1e-9 for x in pitch)
    assert np.all(independent_distance(np.array([p["position"] for p in poses]), m) >= clearance)
    pts = np.concatenate([dense(leg["path"], clearance / 8) for leg in d["legs"]])
    assert independent_distance(pts, m).min() >= clearance * (1 - 1e-6)
    files = waypoints.write(d, "mavlink", tmp_path / "bunny.mavlink", origin=(47.3769, 8.5417, 408), unit_m=100)
    for f in files:
        loader = mavwp.MAVWPLoader()
        loader.load(str(f))
        cmds = [loader.wp(i).command for i in range(loader.count())]
        assert cmds[1] == mavutil.mavlink.MAV_CMD_NAV_TAKEOFF
        assert cmds[-1] == mavutil.mavlink.MAV_CMD_NAV_LAND
