"""`viewplan report` end to end on generated meshes, with one broken file skipped."""

import csv

import numpy as np
import pytest
import trimesh

from viewplan.cli import main


@pytest.mark.slow
def test_report_tables_figures_and_scene(tmp_path, monkeypatch):
    monkeypatch.setenv("VIEWPLAN_CACHE_DIR", str(tmp_path / "cache"))
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box().subdivide().export(meshes / "box.ply")
    trimesh.creation.icosphere(subdivisions=2).export(meshes / "ball.obj")
    (meshes / "broken.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 2\nend_header\n")
    (meshes / "MANIFEST.tsv").write_text("file\tobject\nbox.ply\tknot\nball.obj\tduck\n")  # knot: the paper's 0.99
    out = tmp_path / "out"
    args = ["report", str(meshes), "--out", str(out), "--cameras", "sphere:16", "--width", "64", "--height", "48",
            "--episodes", "15", "--fig8-rccs", "1.0", "0.9", "--fig8-episodes", "5", "--time-limit", "5",
            "--paper-rcc", "--episodes-for", "ball=25"]
    assert main([*args[:-2], "--episodes-for", "ball"]) == 2
    assert main(args) == 0
    import json

    records = {r["name"]: r for r in json.loads((out / "results.json").read_text())}
    assert records["box"]["rcc"] == 0.99 and records["ball"]["rcc"] == 1.0
    assert records["box"]["episodes"] == 15 and records["box"]["visibility"] == "surface"
    assert records["ball"]["episodes"] == 25 and len(records["ball"]["histories"]["td"]) == 25
    assert records["box"]["protocol"]["td:paper"] == "paper" and records["box"]["protocol"]["td"] == "product"
    for r in (r for r in records.values() if not r["error"]):  # the ablation: greedy from the chosen start
        paper = {m.split(":")[0] for m in r["views"] if m.endswith(":paper")}
        assert paper and set(r["greedy_from_policy_start"]) == paper
        assert all(r["lower_bound"] <= n <= r["candidates"] for n in r["greedy_from_policy_start"].values())
        assert set(r["fig6"]) == {"sarsa", "td"}  # Figure 6's numbers, as drawn
        assert all(f["starts"] == r["candidates"] and f["chosen_views"] >= f["best_views"] >= r["lower_bound"]
                   for f in r["fig6"].values())
    # both protocols plan with one training of each agent: the same plans as training apart
    from viewplan import pipeline
    from viewplan.spec import JobSpec

    for method in ("td", "watkins-q"):
        for protocol in ("paper", "product"):
            spec = JobSpec(mesh=str(meshes / "box.ply"), cameras="sphere:16", width=64, height=48, episodes=15,
                           rcc=0.99, method=method, protocol=protocol, jobs=1)
            result = pipeline.run(spec)
            key = f"{method}:paper" if protocol == "paper" else method
            assert (records["box"]["views"][key], records["box"]["sources"][key], records["box"]["histories"][method]) \
                == (result.plan.n_views, result.plan.source, result.agent.history)
    table = (out / "table.md").read_text()
    header = table.splitlines()[0]
    assert header in ("| | ball | box |", "| | box | ball |") and "Skipped: broken" in table and "**" in table
    rows = {r[0]: r[1:] for r in csv.reader(open(out / "table.csv"))}
    assert rows["RCC"] == ["1.0", "0.99"] or rows["RCC"] == ["0.99", "1.0"]
    for method in ("Greedy", "SARSA", "Watkins-Q", "TD", "TD (paper's protocol)", "Multi-start greedy",
                   "Exact (best plan)"):
        assert all(int(v) > 0 for v in rows[method])
    for k in range(2):  # agents never worse than greedy, exact never above them, bound below the best plan
        assert all(int(rows[m][k]) <= int(rows["Greedy"][k]) for m in ("SARSA", "Watkins-Q", "TD"))
        assert int(rows["Proven lower bound"][k]) <= int(rows["Exact (best plan)"][k])
    for name in ("fig7_convergence.png", "fig8_views_vs_rcc.png", "meshes/box_coverage.png",
                 "meshes/box_greedy_overlap.png", "meshes/box_fig6.png", "meshes/ball_fig6.png",
                 "meshes/box_viewer.html", "run.json"):
        assert (out / name).stat().st_size > 100
    scene = trimesh.load(out / "meshes" / "box_coverage.glb")
    assert "coverage" in scene.geometry and any(k.startswith("camera_") for k in scene.geometry)
    merged = tmp_path / "merged"
    assert main(["report", "--from-results", str(out / "results.json"), str(out / "results.json"),
                 "--out", str(merged)]) == 0
    assert (merged / "table.md").read_text() == table
    assert (merged / "fig7_convergence.png").stat().st_size > 100
    # --resume keeps the meshes done (the broken one runs again) and leaves their pictures alone
    stamp = (out / "meshes" / "box_coverage.png").stat().st_mtime_ns
    before = json.loads((out / "results.json").read_text())
    assert main([*args, "--resume"]) == 0
    assert (out / "meshes" / "box_coverage.png").stat().st_mtime_ns == stamp
    assert json.loads((out / "results.json").read_text()) == before and (out / "table.md").read_text() == table
    # a re-run reuses the cached visibility
    cached = sorted((tmp_path / "cache" / "visibility").iterdir())
    assert main(args) == 0
    assert sorted((tmp_path / "cache" / "visibility").iterdir()) == cached


def test_fig6_pairs_each_visited_state_with_its_return():
    from viewplan.rl import planning
    from viewplan.rl.plots import policy_value, value_scatter, value_summary

    from .helpers import random_instance

    inst = random_instance(44, views=12)
    agent = planning.train(inst, "td", 1.0, episodes=300, seed=0)[0]
    d = value_scatter(agent)
    est, act = d["estimated"], d["actual"]
    views, _ = planning.rollout(agent, int(agent.env.starts[0]))
    first = tuple(views[:1])
    assert -len(views) in act and policy_value(agent, first) in est
    assert np.all(act <= -1) and len(est) == len(act) >= len(agent.env.starts)
    assert np.corrcoef(est, act)[0, 1] > 0.5  # a trained value tracks the return
    assert d["initial"].sum() == len(np.unique(agent.env.starts))  # every start, each once
    lengths = {int(c): len(planning.rollout(agent, int(c))[0]) for c in np.unique(agent.env.starts)}
    assert {x for x, _ in d["best"]} == {-float(min(lengths.values()))}
    chosen = int(planning.policy_plan(agent, "value")[0][0])  # the paper's protocol starts there
    assert d["chosen"] == (-float(lengths[chosen]), planning.start_value(agent, chosen))
    s = value_summary(d)
    assert (s["chosen_views"], s["best_views"]) == (lengths[chosen], min(lengths.values()))
    assert (s["states"], s["starts"]) == (len(act), len(lengths))
    assert s["mean_error"] == pytest.approx(np.mean(est - act), abs=1e-3)


def test_a_report_spec_checks_its_fields():
    from viewplan.errors import InvalidInputError
    from viewplan.report.settings import ReportSpec

    assert ReportSpec().base.cameras == "sphere:300" and "td:paper" in ReportSpec().methods
    ReportSpec(methods=("lambda-greedy:0.5", "td:paper"))
    for bad, field in (({"methods": ("greedy:paper",)}, "method"), ({"methods": ("nope",)}, "method"),
                       ({"fig8_rccs": (1.5,)}, "rcc"), ({"fig8_episodes": -1}, "fig8_episodes"),
                       ({"fig8_time_limit": 0}, "fig8_time_limit")):
        with pytest.raises(InvalidInputError) as err:
            ReportSpec(**bad)
        assert err.value.field == field
