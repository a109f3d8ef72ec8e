"""Collision-free legs (viewplan.motion): checked with trimesh's closest-point and inside queries on
points a fiftieth of the clearance apart, not with the FCL queries the planner uses."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from viewplan import mesh as vm
from viewplan.errors import FlightError
from viewplan.motion import FlightLegs, Scene
from viewplan.tour import plan_tour

UP = (0.0, 0.0, 1.0)


def boxes(*parts) -> trimesh.Trimesh:
    """Axis-aligned boxes ((extents), (centre)) as one mesh."""
    out = []
    for extents, centre in parts:
        b = trimesh.creation.box(extents=extents)
        b.apply_translation(centre)
        out.append(b)
    return trimesh.util.concatenate(out)


def flown(tour, step: float) -> np.ndarray:
    """Points along every leg flown, at most ``step`` apart."""
    pts = []
    for leg in tour.legs:
        path = np.asarray(leg["path"], float)
        for a, b in zip(path[:-1], path[1:], strict=True):
            n = max(2, int(np.ceil(np.linalg.norm(b - a) / step)) + 1)
            pts.append(a + (b - a) * np.linspace(0, 1, n)[:, None])
    return np.concatenate(pts)


def assert_safe(tm: trimesh.Trimesh, tour, clearance: float, floor: float | None = None, skip_takeoff=False):
    pts = flown(tour, clearance / 50)
    if skip_takeoff:  # the vertical climb and descent at the take-off point, which stands on the ground
        start = np.asarray(tour.start)
        pts = pts[np.linalg.norm((pts - start)[:, :2], axis=1) > 1e-9]
    dist = trimesh.proximity.closest_point(tm, pts)[1]
    assert not tm.contains(pts).any()
    assert dist.min() >= clearance * (1 - 1e-6), dist.min()
    if floor is not None:
        assert pts[:, 2].min() >= floor - 1e-9
    return dist.min()


def straight_hits(tm, a, b, clearance) -> bool:
    """Whether the straight segment a-b comes nearer than the clearance (the failing control)."""
    pts = np.asarray(a) + (np.asarray(b) - np.asarray(a)) * np.linspace(0, 1, 2001)[:, None]
    return bool(trimesh.proximity.closest_point(tm, pts)[1].min() < clearance or tm.contains(pts).any())


def scene_of(tm, clearance, floor=None, ceiling=None) -> Scene:
    return Scene(vm.from_arrays(tm.vertices, tm.faces), clearance, UP, floor, ceiling)


def test_a_leg_between_views_on_either_side_of_a_tower_goes_round_it():
    tm = boxes(((1.0, 1.0, 6.0), (0, 0, 3)))  # a 6 m tower on the ground
    a, b = (2.0, 0.0, 3.0), (-2.0, 0.1, 3.5)
    assert straight_hits(tm, a, b, 0.5)
    tour = plan_tour([0, 1], np.array([a, b]), FlightLegs(scene_of(tm, 0.5, floor=0.3)))
    assert_safe(tm, tour, 0.5, floor=0.3)
    assert all(np.allclose(leg["path"][0], p) for leg, p in zip(tour.legs, (a, b), strict=True))
    # round the 1 m tower at 0.5: at most twice half a lap of the 2 x 2 square plus its ends
    assert tour.tour_length < 2 * (4 + 2 * 1.5)


def test_a_leg_through_a_thick_box_keeps_out_of_it():
    tm = boxes(((4.0, 4.0, 4.0), (0, 0, 3)))  # deeper inside than the clearance
    for a, b in (((-3.5, 0, 3), (3.5, 0.2, 3.1)), ((-3, 1, 1.5), (3, -1, 4.5))):
        assert straight_hits(tm, a, b, 0.5)
        tour = plan_tour([0, 1], np.array([a, b]), FlightLegs(scene_of(tm, 0.5, floor=0.5)))
        assert_safe(tm, tour, 0.5, floor=0.5)


def test_a_leg_across_an_arch_flies_through_or_round_it_and_never_into_it():
    # two pillars and a lintel: the straight leg between the views crosses the lintel
    tm = boxes(((1, 1, 4), (-2, 0, 2)), ((1, 1, 4), (2, 0, 2)), ((5, 1, 1), (0, 0, 4.5)))
    a, b = (0.0, -3.0, 5.5), (0.0, 3.0, 3.0)
    assert straight_hits(tm, a, b, 0.4)
    tour = plan_tour([0, 1], np.array([a, b]), FlightLegs(scene_of(tm, 0.4, floor=0.4)))
    assert_safe(tm, tour, 0.4, floor=0.4)


def courtyard() -> trimesh.Trimesh:
    """A 6 x 6 m square of walls 2 m high and 1 m thick round a 4 x 4 m yard."""
    return boxes(((6, 1, 2), (0, 2.5, 1)), ((6, 1, 2), (0, -2.5, 1)), ((1, 4, 2), (2.5, 0, 1)),
                 ((1, 4, 2), (-2.5, 0, 1)))


def test_a_view_in_a_courtyard_is_reached_over_the_wall_from_a_take_off_point_outside():
    tm = courtyard()
    views = np.array([(0.0, 0.0, 1.0), (5.0, 0.0, 1.0)])
    tour = plan_tour([0, 1], views, FlightLegs(scene_of(tm, 0.3, floor=0.2)), start=(6.0, 2.0, 0.0))
    assert_safe(tm, tour, 0.3, floor=0.2, skip_takeoff=True)
    highest = max(np.asarray(leg["path"])[:, 2].max() for leg in tour.legs)
    assert highest >= 2.0 + 0.3 - 1e-9  # over the wall, by the clearance at least
    first = np.asarray(tour.legs[0]["path"])  # the take-off: straight up to the floor first
    assert np.allclose(first[0], (6.0, 2.0, 0.0)) and np.allclose(first[1], (6.0, 2.0, 0.2))


def test_a_leg_with_no_solution_under_the_ceiling_is_an_error_naming_the_views():
    tm = courtyard()
    views = np.array([(0.0, 0.0, 1.0), (5.0, 0.0, 1.0)])
    with pytest.raises(FlightError, match="no leg from view 0 to view 1 .* below the ceiling 2.1") as err:
        plan_tour([0, 1], views, FlightLegs(scene_of(tm, 0.3, floor=0.2, ceiling=2.1)))
    assert err.value.field == "tour"
    # with room over the wall the same views are flown
    plan_tour([0, 1], views, FlightLegs(scene_of(tm, 0.3, floor=0.2, ceiling=2.4)))


@pytest.mark.parametrize("where, why", [((0.0, 0.0, 3.0), "inside the object"), ((0.0, 0.0, 6.2), "from the surface"),
                                        ((3.0, 0.0, 0.1), "below the floor")])
def test_a_view_that_cannot_be_flown_to_is_an_error_saying_why(where, why):
    tm = boxes(((1.0, 1.0, 6.0), (0, 0, 3)))
    with pytest.raises(FlightError, match=why):
        plan_tour([0, 1], np.array([where, (3.0, 3.0, 3.0)]), FlightLegs(scene_of(tm, 0.5, floor=0.3)))


ROADMAP = """
import hashlib, numpy as np, trimesh
from viewplan import mesh as vm, motion
tm = trimesh.creation.box(extents=(1, 1, 6))
tm.apply_translation((0, 0, 3))
sc = motion.Scene(vm.from_arrays(tm.vertices, tm.faces), 0.5, (0.0, 0.0, 1.0), 0.3)
v, e = motion.roadmap(sc, *sc.box(np.array([(2.0, 0, 3), (-2.0, 0, 3)])))
assert len(v) == motion.ROADMAP_MILESTONES and len(e) > len(v)
print(hashlib.sha256(v.tobytes() + e.tobytes()).hexdigest())
"""


def test_the_roadmap_is_the_same_for_the_same_scene_in_every_process():
    import subprocess
    import sys

    runs = [subprocess.run([sys.executable, "-c", ROADMAP], capture_output=True, text=True, timeout=120, check=True)
            for _ in range(2)]
    assert runs[0].stdout == runs[1].stdout and len(runs[0].stdout.strip()) == 64
    assert "leaked" not in runs[0].stderr  # OMPL's objects are freed before the interpreter exits


def test_the_cli_refuses_a_tour_it_cannot_fly_with_exit_2_and_flies_it_with_room(tmp_path, capsys, monkeypatch):
    import json

    from viewplan.cli import main

    mesh = tmp_path / "yard.ply"
    courtyard().export(mesh)
    cams = tmp_path / "cams.json"
    cams.write_text(json.dumps({"cameras": [{"position": [0, 0, 1], "look_at": [2, 0, 1]},
                                            {"position": [5, 0, 1], "look_at": [3, 0, 1]}]}))
    args = ["plan", str(mesh), "--cameras", str(cams), "--width", "48", "--height", "36", "--rcc", "1.0",
            "--ground", "0", "--min-altitude", "0.2", "--min-clearance", "0.3", "--tour",
            "--json"]
    monkeypatch.setenv("VIEWPLAN_CACHE_DIR", str(tmp_path / "cache"))
    assert main([*args, "--max-altitude", "2.1"]) == 2
    err = capsys.readouterr().err
    assert "no leg from view 0 to view 1" in err and "ceiling" in err and "Traceback" not in err
    assert main(args) == 0
    plan = json.loads(capsys.readouterr().out)
    assert plan["n_views"] == 2 and plan["flight_scene"]["clearance"] == 0.3
    top = max(np.asarray(leg["path"])[:, 2].max() for leg in plan["legs"])
    assert top >= 2.3 - 1e-9 and all(leg["clearance"] >= 0.3 - 1e-9 for leg in plan["legs"])


@pytest.fixture(scope="module")
def tower_plan(tmp_path_factory):
    """Orbit views round a Z-up tower on the ground, flown from a take-off point beside it."""
    from viewplan import pipeline
    from viewplan.spec import JobSpec

    tmp = tmp_path_factory.mktemp("mission")
    tm = boxes(((1.0, 1.0, 3.0), (0, 0, 1.5)))
    m = vm.from_arrays(tm.vertices, tm.faces)
    spec = JobSpec(mesh=m, cameras="orbit:2x8", width=48, height=36, ground=0.0, min_altitude=0.3, rcc=0.95,
                   min_clearance=0.4, tour_start=(3.0, 0.5, 0.0), up="+z", cache_dir=str(tmp / "cache"))
    return tmp, m, pipeline.run(spec).to_dict()


ORIGIN = (47.3769, 8.5417, 408.0)


@pytest.mark.xdist_group("mission")
@pytest.mark.parametrize("fmt, autopilot", [("mavlink", "px4"), ("mavlink", "ardupilot"), ("qgc", "px4"),
                                            ("qgc", "ardupilot"), ("mavlink", "ardupilot-4.3"), ("litchi", None),
                                            ("wpml", None)])
def test_every_exported_mission_flies_safely_and_photographs_every_view_as_planned(tower_plan, fmt, autopilot):
    from viewplan import preflight, waypoints

    tmp, m, plan = tower_plan
    files = waypoints.write(plan, fmt, tmp / f"{fmt}-{autopilot}.{fmt}", origin=ORIGIN, autopilot=autopilot or "px4")
    photographed = 0
    for f in files:
        r = preflight.check(f, m, ORIGIN, plan=plan, autopilot=autopilot or "px4")
        assert r["lowest_clearance"] >= 0.4 * (1 - 1e-6) and r["lowest_above_floor"] >= -1e-6
        photographed += len(r["photos"])
        assert not [p for p in r["problems"] if "no photo" not in p], r["problems"]  # other flights' views
    assert photographed == plan["n_views"]


@pytest.mark.xdist_group("mission")
def test_check_mission_flags_a_waypoint_moved_into_the_tower_and_a_yaw_ardupilot_ignores(tower_plan, capsys):
    from viewplan import waypoints
    from viewplan.cli import main

    tmp, m, plan = tower_plan
    mesh = tmp / "tower.ply"
    trimesh.Trimesh(m.vertices, m.faces).export(mesh)
    (tmp / "plan.json").write_text(__import__("json").dumps(plan))
    out = tmp / "one.mavlink"
    waypoints.write({**plan, "flights": None}, "mavlink", out, origin=ORIGIN)
    args = ["check-mission", str(out), "--mesh", str(mesh), "--origin", ",".join(map(str, ORIGIN)),
            "--plan", str(tmp / "plan.json")]
    assert main(args) == 0 and capsys.readouterr().out.strip().endswith("safe")
    # a PX4 mission flown by ArduPilot: the views' yaw (NAV_WAYPOINT param4) is ignored
    assert main([*args, "--autopilot", "ardupilot"]) == 1
    assert "heading" in capsys.readouterr().out
    rows = out.read_text().splitlines()
    k = next(i for i, r in enumerate(rows) if i > 1 and r.split("\t")[3] == "16")  # the first waypoint after home
    cols = rows[k].split("\t")
    home = rows[1].split("\t")
    cols[8], cols[9], cols[10] = home[8], home[9], "1.5"  # into the tower: over home, 1.5 m up, ... moved
    lat, lon = waypoints.enu_to_geodetic(np.array([[0.0, 0.0, 1.5]]), ORIGIN)[0][:2]
    cols[8], cols[9] = f"{lat:.9f}", f"{lon:.9f}"
    rows[k] = "\t".join(cols)
    out.write_text("\n".join(rows) + "\n")
    assert main(args) == 1
    text = capsys.readouterr().out
    assert "from the surface" in text and "UNSAFE" in text


@pytest.mark.xdist_group("mission")
def test_an_export_refuses_a_leg_moved_into_the_tower_or_under_the_floor(tower_plan):
    import copy

    from viewplan import waypoints

    tmp, m, plan = tower_plan
    waypoints.write(plan, "csv", tmp / "ok.csv", mesh=m)
    k = next(i for i, leg in enumerate(plan["legs"]) if leg["from"] != "start" and leg["to"] != "start")
    inside = copy.deepcopy(plan)
    inside["legs"][k]["path"].insert(1, [0.0, 0.0, 1.5])  # through the tower; its recorded clearance is stale
    waypoints.write(inside, "csv", tmp / "stale.csv")
    with pytest.raises(FlightError, match=f"leg {k} .* from the surface"):
        waypoints.write(inside, "mavlink", tmp / "in.mavlink", origin=ORIGIN, mesh=m)
    low = copy.deepcopy(plan)
    low["legs"][k]["path"].insert(1, [3.0, 3.0, 0.1])  # under the floor at 0.3
    with pytest.raises(FlightError, match=f"leg {k} .* below the floor"):
        waypoints.write(low, "litchi", tmp / "low.csv", origin=ORIGIN)
    near = copy.deepcopy(plan)
    near["legs"][k]["clearance"] = 0.39
    with pytest.raises(FlightError, match="nearer than min_clearance 0.4"):
        waypoints.write(near, "json", tmp / "near.json")
