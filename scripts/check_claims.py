"""Check every figure that docs/results/README.md and docs/benchmarks.md state about the committed
Table 1 run against docs/results/results.json.

Each claim is a sentence (or table row) rendered from the results; the document must contain it
word for word (line breaks and indentation count as one space). A number changed by one in a
document no longer matches its claim. Run from anywhere:

    python scripts/check_claims.py [--root DIR]

Exit status 0 when every claim is found, 1 otherwise (each missing claim printed with what the
results say).
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

AGENTS = ("sarsa", "watkins-q", "td")
NAMES = {"sarsa": "SARSA", "watkins-q": "Watkins-Q", "td": "TD"}


def pct(a: float, b: float) -> float:
    """Reduction of b against a, in percent."""
    return 100.0 * (a - b) / a


def per_mesh(records, method: str) -> tuple[float, int, int]:
    """Mean reduction against greedy per mesh (percent), meshes better, meshes worse."""
    cuts = [pct(r["views"]["greedy"], r["views"][method]) for r in records]
    return (sum(cuts) / len(cuts), sum(c > 0 for c in cuts), sum(c < 0 for c in cuts))


def claims(records: list[dict], paper_objects: dict[str, str]) -> dict[str, list[str]]:
    """File name (under docs/) -> the texts it must contain."""
    n = len(records)
    total = {m: sum(r["views"][m] for r in records) for m in records[0]["views"]}
    bound = sum(r["lower_bound"] for r in records)
    out: dict[str, list[str]] = {"results/README.md": [], "benchmarks.md": []}
    doc = out["results/README.md"]
    doc.append(f"| {total['greedy']} | {total['alternating']} | "
               + " / ".join(str(total[f"{a}:paper"]) for a in AGENTS) + " | "
               + " / ".join(str(total[a]) for a in AGENTS)
               + f" | {total['multistart-greedy']} | {total['exact']} | {bound} |")
    paper = {a: per_mesh(records, f"{a}:paper") for a in AGENTS}
    doc.append("The policy alone from its best-valued start beats greedy: "
               + ", ".join(f"{NAMES[a]} by {paper[a][0]:.1f}% per mesh on average (better on {paper[a][1]}, "
                           f"worse on {paper[a][2]})" for a in ("td", "sarsa", "watkins-q")) + ".")
    matched = [r for r in records if paper_objects.get(r["name"], "extra") != "extra"]
    g, t = sum(r["views"]["greedy"] for r in matched), sum(r["views"]["td:paper"] for r in matched)
    doc.append(f"Over the {len(matched)} matched objects TD is {pct(g, t):.0f}% below greedy in total")
    both = {a: sum(r["views"][f"{a}:paper"] < min(r["views"]["greedy"], r["views"]["alternating"]) for r in records)
            for a in AGENTS}
    doc.append("SARSA / Watkins-Q / TD beat both baselines (fewer views than greedy and than alternating-λ) on "
               + " / ".join(str(both[a]) for a in AGENTS) + f" of {n} meshes")
    ours = {a: per_mesh(records, a) for a in AGENTS}
    lo, hi = min(v[0] for v in ours.values()), max(v[0] for v in ours.values())
    worse = max(v[2] for v in ours.values())
    blo, bhi = min(v[1] for v in ours.values()), max(v[1] for v in ours.values())
    doc.append(f"is {lo:.1f}-{hi:.1f}% below greedy per mesh on average, "
               + ("never worse" if worse == 0 else f"worse on at most {worse}")
               + f", and better on {blo}-{bhi} of {n} meshes")
    policy = {a: sum(r["sources"][a] == "policy" for r in records) for a in AGENTS}
    doc.append(f"The plan comes from the rolled-out policy on {policy['td']} of {n} meshes for TD, "
               f"{policy['sarsa']} for SARSA and {policy['watkins-q']} for Watkins-Q")
    agents_ours = [total[a] for a in AGENTS]
    doc.append(f"Multi-start greedy totals {total['multistart-greedy']} views; the agents under our protocol "
               f"{min(agents_ours)}-{max(agents_ours)}")
    doc.append(f"(TD: {total['multistart-greedy'] - total['td']} views over {n} meshes)")
    optimal = sum(bool(r["optimal"]) for r in records)
    doc.append(f"proves the optimum on {optimal} meshes and totals {total['exact']} views against a proven bound "
               f"of {bound}")
    doc.append(f"Alternating-λ** is no better than greedy: {total['alternating']} against {total['greedy']} in total")
    ms = [v for r in records for v in r["ms_per_episode"].values()]
    doc.append(f"{min(ms):.2f}-{max(ms):.0f} ms per episode over all meshes and agents, {sum(ms) / len(ms):.1f} ms on "
               "average")
    curves = {a: _thousands(records, a) for a in AGENTS}
    greedy_mean = total["greedy"] / n
    doc.append(f"TD's mean views per training episode fall from {curves['td'][0]:.2f} in the first thousand "
               f"episodes to {curves['td'][-1]:.2f} in the last, towards greedy's mean of {greedy_mean:.2f}")
    doc.append(f"SARSA's fall from {curves['sarsa'][0]:.2f} to {curves['sarsa'][-1]:.2f}")
    w = curves["watkins-q"]
    doc.append(f"Watkins-Q's stays between {min(w):.2f} and {max(w):.2f} per thousand episodes")
    for rcc in ("0.98", "0.94"):
        at = {m: sum(r["by_rcc"][rcc][m] for r in records) for m in records[0]["by_rcc"][rcc]}
        doc.append(f"At RCC {rcc} greedy totals {at['greedy']} views, the agents under the paper's protocol "
                   + " / ".join(str(at[f"{a}:paper"]) for a in AGENTS) + ", under ours "
                   + " / ".join(str(at[a]) for a in AGENTS) + f", multi-start greedy {at['multistart-greedy']}")
    train = {a: sum(r["seconds"][f"{a}:paper"] for r in records) for a in AGENTS}
    rest = sum(t for r in records for m, t in r["seconds"].items() if not m.endswith(":paper"))
    heaviest = max(records, key=lambda r: sum(r["seconds"][f"{a}:paper"] for a in AGENTS))
    doc.append(f"Training took {sum(train.values()):,.0f} s of core time in all (SARSA {train['sarsa']:,.0f}, "
               f"Watkins-Q {train['watkins-q']:,.0f}, TD {train['td']:,.0f}); the other rows {rest:,.0f} s. "
               f"{heaviest['name']} alone trained for "
               f"{sum(heaviest['seconds'][f'{a}:paper'] for a in AGENTS):,.0f} s")
    big = sorted(records, key=lambda r: -r["views"]["greedy"])[:3]
    doc.append(f"{', '.join(r['name'] for r in big[:2])} and {big[2]['name']} "
               f"({sum(r['views']['greedy'] for r in big)} of the {total['greedy']} greedy views)")
    by_name = {r["name"]: r for r in records}
    spans = {k: (min(by_name[k]["views"].values()), max(by_name[k]["views"].values()))
             for k in ("terrain_jacksboro_valley", "terrain_st_helens", "statue_lucy", "skull")}
    terrains = "1 view for every method" if spans["terrain_jacksboro_valley"] == spans["terrain_st_helens"] == (
        1, 1) else "more than 1 view"
    doc.append(f"Both terrains need {terrains}; statue_lucy needs {spans['statue_lucy'][0]}-{spans['statue_lucy'][1]} "
               f"and skull {spans['skull'][0]}-{spans['skull'][1]} views, whatever the method.")
    below = [rcc for rcc in records[0]["by_rcc"] if float(rcc) < 1.0]
    never_fewer = all(sum(r["by_rcc"][rcc][f"{a}:paper"] for r in records) >= sum(r["by_rcc"][rcc]["greedy"]
                                                                                for r in records)
                      for rcc in below for a in AGENTS)
    doc.append(f"From RCC {max(below)} to {min(below)} the agents under the paper's protocol total "
               + ("at least as many views as greedy at every RCC" if never_fewer else "fewer views than greedy "
                  "at some RCC"))
    doc += _ablation_and_figure6(records, total)
    for r in records:
        v = r["views"]
        best_ours = min(v[a] for a in AGENTS)
        doc.append(f"| {v['greedy']} | {v['td:paper']} ({_signed(pct(v['greedy'], v['td:paper']))}) | {v['td']} "
                   f"({_signed(pct(v['greedy'], v['td']))}) | {best_ours} | {v['exact']} / {r['lower_bound']} |")
    episodes = sorted({r["episodes"] for r in records})
    out["benchmarks.md"].append(f"{episodes[0] // 1000}K episodes per agent on every mesh and {episodes[-1] // 1000}K "
                                "on duck and knot")
    return out


def _ablation_and_figure6(records, total: dict) -> list[str]:
    """Greedy from the start each paper-protocol policy chose, and what Figure 6 shows, over the meshes
    whose retraining (scripts/fig6.py) reproduced every agent's plan."""
    done = [r for r in records if r.get("greedy_from_policy_start") and r.get("fig6")]
    n, others = len(done), [r["name"] for r in records if r not in done]
    paper = {a: sum(r["views"][f"{a}:paper"] for r in done) for a in AGENTS}
    start = {a: sum(r["greedy_from_policy_start"][a] for r in done) for a in AGENTS}
    fewer = {a: sum(r["views"][f"{a}:paper"] < r["greedy_from_policy_start"][a] for r in done) for a in AGENTS}
    more = {a: sum(r["views"][f"{a}:paper"] > r["greedy_from_policy_start"][a] for r in done) for a in AGENTS}
    out = [f"reproduced every agent's paper-protocol plan on {n} of {len(records)} meshes (all but "
           + ", ".join(others) + ")",
           f"On those {n} meshes greedy from the start each paper-protocol policy chose totals "
           + " / ".join(str(start[a]) for a in AGENTS) + " views (SARSA / Watkins-Q / TD), against the policies' "
           + " / ".join(str(paper[a]) for a in AGENTS),
           "the policy needs fewer views than greedy from its own start on "
           + " / ".join(str(fewer[a]) for a in AGENTS) + f" of {n} meshes and more on "
           + " / ".join(str(more[a]) for a in AGENTS)]
    shown = ("sarsa", "td")
    best = {a: sum(r["fig6"][a]["chosen_views"] == r["fig6"][a]["best_views"] for r in done) for a in shown}
    out.append(f"the start the policy chose has the shortest rollout of all starts on {best['sarsa']} of {n} meshes "
               f"for SARSA and {best['td']} for TD")
    err = {a: [r["fig6"][a]["mean_error"] for r in done] for a in shown}
    out.append("The mean of estimated less actual return over the states drawn lies between "
               + " and ".join(f"{min(err[a]):+.2f} and {max(err[a]):+.2f} for {NAMES[a]}" for a in shown))
    by_name = {r["name"]: r for r in done}
    for name in ("bunny", "duck"):
        f = by_name[name]["fig6"]
        out.append(f"On {name}, " + "; ".join(
            f"{NAMES[a]}'s chosen start rolls out in {f[a]['chosen_views']} views and its best starts in "
            f"{f[a]['best_views']}" for a in shown))
    return out


def _signed(x: float) -> str:
    return f"{x:+.0f}%"


def _thousands(records, agent: str) -> list[float]:
    curves = [r["histories"][agent] for r in records if r["histories"].get(agent)]
    n = min(len(c) for c in curves)
    means = [sum(c[k] for c in curves) / len(curves) for k in range(n)]
    return [sum(means[a:a + 1000]) / len(means[a:a + 1000]) for a in range(0, n, 1000)]


def normalise(text: str) -> str:
    return re.sub(r"\s+", " ", text)


def check(root: Path) -> list[str]:
    """The claims the documents under ``root`` lack, each with what the results say."""
    records = json.loads((root / "docs" / "results" / "results.json").read_text())
    manifest = root.parent / "shared" / "meshes" / "MANIFEST.tsv"
    paper_objects = _objects(root / "docs" / "results" / "README.md")
    if manifest.is_file():
        rows = [line.split("\t") for line in manifest.read_text().splitlines()]
        paper_objects.update({Path(r[0]).stem: r[1] for r in rows[1:] if len(r) > 1})
    missing = []
    for name, texts in claims(records, paper_objects).items():
        body = normalise((root / "docs" / name).read_text())
        missing += [f"docs/{name}: {t}" for t in texts if normalise(t) not in body]
    return missing


def _objects(readme: Path) -> dict[str, str]:
    """Mesh -> the paper's object, from the per-mesh table's first column ("bunny (cat)")."""
    found = re.findall(r"^\| (\w+) \((\w+)\) \|", readme.read_text(), flags=re.M)
    return dict(found)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[1],
                        help="the repository (default: this script's)")
    args = parser.parse_args(argv)
    missing = check(args.root)
    for line in missing:
        print(f"not found: {line}")
    print(f"claims: {'all found' if not missing else f'{len(missing)} not found'}")
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
