"""Retrain SARSA and TD on meshes of the committed Table 1 run with its settings and redraw their
Figure 6 (the run keeps no trained networks). Each retrained agent's paper-protocol plan is checked
against results.json, so a figure is only replaced when the retraining reproduces the run.

    python scripts/fig6.py ../shared/meshes/bunny.ply ../shared/meshes/duck.ply --out docs/results/meshes
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from viewplan import JobSpec, pipeline
from viewplan.report.experiments import paper_rcc
from viewplan.rl import planning
from viewplan.rl.plots import write_value_scatter

ROOT = Path(__file__).resolve().parents[1]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("meshes", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--results", type=Path, default=ROOT / "docs" / "results" / "results.json")
    args = parser.parse_args(argv)
    records = {r["name"]: r for r in json.loads(args.results.read_text())}
    failed = 0
    for path in args.meshes:
        r = records[path.stem]
        rcc = paper_rcc(path, 1.0)
        vis = pipeline.visibility(JobSpec(mesh=path, cameras=f"sphere:{r['candidates']}", width=320, height=240,
                                          visibility=r["visibility"]))
        inst = pipeline.instance_of(vis)
        agents = {}
        for name in ("sarsa", "td"):
            agent, _ = planning.train(inst, name, rcc, episodes=r["episodes"], seed=0, time_limit=1e7)
            views, _, _ = planning.policy_plan(agent, "value")  # the paper's protocol
            want = r["views"][f"{name}:paper"]
            failed += len(views) != want
            print(f"{path.stem} {name}: {r['episodes']} episodes, paper-protocol plan {len(views)} views "
                  f"(committed run: {want}) {'reproduced' if len(views) == want else 'NOT reproduced'}", flush=True)
            agents[name] = agent
        if not failed:
            write_value_scatter(agents, args.out / f"{path.stem}_fig6.png",
                                title=f"{path.stem}: estimated against actual return")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
