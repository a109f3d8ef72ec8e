"""Retrain the agents of the committed Table 1 run with its settings, redraw Figure 6 (SARSA and TD)
and record its numbers (`fig6`) and the ablation `greedy_from_policy_start` (the run keeps no trained
networks). A mesh is only updated when every retrained agent's paper-protocol plan reproduces
results.json; meshes already recorded are skipped, so an interrupted run resumes.

    python scripts/fig6.py ../shared/meshes --out docs/results/meshes --jobs 2
"""

from __future__ import annotations

import argparse
import os
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # as in the run's Ray workers

from viewplan import JobSpec, pipeline, registry  # noqa: E402
from viewplan.planners import greedy  # noqa: E402
from viewplan.report.experiments import expand, load_results, paper_rcc, write_results  # noqa: E402
from viewplan.rl import planning  # noqa: E402
from viewplan.rl.plots import FIGURE6_AGENTS, value_scatter, value_summary, write_value_scatter  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def retrain(path: Path, record, name: str):
    """One agent as the run trained it: (its Figure 6 scatter, or None for an agent the figure does not
    show; paper-protocol views; greedy views from the start that plan chose)."""
    rcc = paper_rcc(path, 1.0)
    vis = pipeline.visibility(JobSpec(mesh=path, cameras=f"sphere:{record.candidates}", width=320, height=240,
                                      visibility=record.visibility))
    inst = pipeline.instance_of(vis)
    agent, _ = planning.train(inst, name, rcc, episodes=record.episodes, seed=0, time_limit=1e7)
    views, _, _ = planning.policy_plan(agent, "value")  # the paper's protocol
    from_start = len(greedy.multistart(inst, rcc, [views[0]])[0].chosen)
    return value_scatter(agent) if name in FIGURE6_AGENTS else None, len(views), from_start


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("meshes", nargs="+", type=Path, help="mesh files or folders")
    parser.add_argument("--out", type=Path, required=True, help="folder of the Figure 6 pictures")
    parser.add_argument("--results", type=Path, default=ROOT / "docs" / "results" / "results.json")
    parser.add_argument("--jobs", type=int, default=1, help="agents trained at once")
    args = parser.parse_args(argv)
    records = load_results(args.results)
    by_name = {r.name: r for r in records}
    paths = [p for p in expand(args.meshes) if p.stem in by_name
             and (set(by_name[p.stem].greedy_from_policy_start) != set(registry.AGENTS)
                  or set(by_name[p.stem].fig6) != set(FIGURE6_AGENTS))]
    # longest training first, so the slowest mesh does not start last
    tasks = sorted(((p, a) for p in paths for a in registry.AGENTS),
                   key=lambda t: -by_name[t[0].stem].seconds.get(f"{t[1]}:paper", 0))
    done: dict[str, dict] = {p.stem: {} for p in paths}
    failed = 0
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = {pool.submit(retrain, p, by_name[p.stem], a): (p, a) for p, a in tasks}
        for fut in as_completed(futures):
            path, name = futures[fut]
            r = by_name[path.stem]
            scatter, n_views, from_start = fut.result()
            want = r.views[f"{name}:paper"]
            ok = n_views == want
            failed += not ok
            print(f"{path.stem} {name}: {r.episodes} episodes, paper-protocol plan {n_views} views "
                  f"(committed run: {want}) {'reproduced' if ok else 'NOT reproduced'}; greedy from its "
                  f"start {from_start}", flush=True)
            done[path.stem][name] = (scatter, from_start) if ok else None
            if len(done[path.stem]) == len(registry.AGENTS) and all(done[path.stem].values()):
                got = done.pop(path.stem)
                write_value_scatter({a: got[a][0] for a in FIGURE6_AGENTS}, args.out / f"{path.stem}_fig6.png",
                                    title=f"{path.stem}: estimated against actual return")
                r.greedy_from_policy_start = {a: got[a][1] for a in registry.AGENTS}
                r.fig6 = {a: value_summary(got[a][0]) for a in FIGURE6_AGENTS}
                write_results(args.results.parent, records)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
