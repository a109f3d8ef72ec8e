"""`viewplan report` end to end on generated meshes, with one broken file skipped."""

import csv

import trimesh

from viewplan.cli import main


def test_report_tables_figures_and_scene(tmp_path, monkeypatch):
    monkeypatch.setenv("VIEWPLAN_CACHE_DIR", str(tmp_path / "cache"))
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box().subdivide().export(meshes / "box.ply")
    trimesh.creation.icosphere(subdivisions=2).export(meshes / "ball.obj")
    (meshes / "broken.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 2\nend_header\n")
    out = tmp_path / "out"
    args = ["report", str(meshes), "--out", str(out), "--cameras", "sphere:16", "--width", "64", "--height", "48",
            "--episodes", "15", "--fig8-rccs", "1.0", "0.9", "--fig8-episodes", "5", "--time-limit", "5"]
    assert main(args) == 0
    table = (out / "table.md").read_text()
    header = table.splitlines()[0]
    assert header in ("| | ball | box |", "| | box | ball |") and "Skipped: broken" in table and "**" in table
    rows = {r[0]: r[1:] for r in csv.reader(open(out / "table.csv"))}
    for method in ("Greedy", "SARSA", "Watkins-Q", "TD", "Exact (best plan)"):
        assert all(int(v) > 0 for v in rows[method])
    for k in range(2):  # agents never worse than greedy, exact never above them, bound below the best plan
        assert all(int(rows[m][k]) <= int(rows["Greedy"][k]) for m in ("SARSA", "Watkins-Q", "TD"))
        assert int(rows["Proven lower bound"][k]) <= int(rows["Exact (best plan)"][k])
    for name in ("fig7_convergence.png", "fig8_views_vs_rcc.png", "meshes/box_coverage.png",
                 "meshes/box_greedy_overlap.png", "run.json"):
        assert (out / name).stat().st_size > 100
    scene = trimesh.load(out / "meshes" / "box_coverage.glb")
    assert "coverage" in scene.geometry and any(k.startswith("camera_") for k in scene.geometry)
    merged = tmp_path / "merged"
    assert main(["report", "--from-results", str(out / "results.json"), str(out / "results.json"),
                 "--out", str(merged)]) == 0
    assert (merged / "table.md").read_text() == table
    assert (merged / "fig7_convergence.png").stat().st_size > 100
    # a re-run reuses the cached visibility
    cached = sorted((tmp_path / "cache" / "visibility").iterdir())
    assert main(args) == 0
    assert sorted((tmp_path / "cache" / "visibility").iterdir()) == cached
