"""Run ``viewplan plan --method best`` and greedy on every mesh of a folder at the given RCCs and write
a Markdown table (docs/results/best.md). Resumable: finished runs are kept in OUT/runs/*.json.

Usage: python scripts/best_table.py ../shared/meshes --out docs/results --time-limit 60 [--shard K/N]
"""

import argparse
import json
import subprocess
import sys
from pathlib import Path

COMMON = ["--cameras", "sphere:300", "--width", "320", "--height", "240", "--json"]


def run(mesh: Path, method: str, rcc: float, time_limit: float, runs: Path) -> dict:
    out = runs / f"{mesh.stem}_{method}_{rcc}.json"
    if out.exists():
        return json.loads(out.read_text())
    cmd = [sys.executable, "-m", "viewplan.cli", "plan", str(mesh), "--method", method, "--rcc", str(rcc),
           "--time-limit", str(time_limit), *COMMON]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        raise SystemExit(f"{mesh.name}: {r.stderr[-500:]}")
    doc = json.loads(r.stdout)
    keep = {k: doc.get(k) for k in ("n_views", "lower_bound", "gap", "optimal", "found_by", "seconds")}
    out.write_text(json.dumps(keep))
    return keep


def main() -> int:
    p = argparse.ArgumentParser()
    p.add_argument("folder")
    p.add_argument("--out", default="docs/results")
    p.add_argument("--time-limit", type=float, default=60.0)
    p.add_argument("--rccs", type=float, nargs="+", default=[1.0, 0.99])
    p.add_argument("--shard", default="0/1", help="K/N: run every N-th mesh from the K-th (table after all)")
    p.add_argument("--table-only", action="store_true", help="write the table of the runs done so far, run nothing")
    args = p.parse_args()
    k, n = (int(x) for x in args.shard.split("/"))
    meshes = sorted(Path(args.folder).glob("*.ply"), key=lambda f: f.stat().st_size)
    runs = Path(args.out) / "runs"
    runs.mkdir(parents=True, exist_ok=True)
    for mesh in [] if args.table_only else meshes[k::n]:
        for rcc in args.rccs:
            run(mesh, "greedy", rcc, args.time_limit, runs)
            run(mesh, "best", rcc, args.time_limit, runs)
            print(f"{mesh.stem} RCC {rcc}: done", flush=True)
    if n > 1 and k != 0:
        return 0
    missing = [m for m in meshes for r in args.rccs if not (runs / f"{m.stem}_best_{r}.json").exists()]
    if missing and not args.table_only:
        print(f"table waits for {len(missing)} runs", flush=True)
        return 0
    meshes = [m for m in meshes if all((runs / f"{m.stem}_best_{r}.json").exists() for r in args.rccs)]
    lines = ["| mesh | RCC | greedy | best | bound | gap | optimal | seconds | found by |", "|---" * 9 + "|"]
    within, optimal = {r: 0 for r in args.rccs}, {r: 0 for r in args.rccs}
    for mesh in meshes:
        for rcc in args.rccs:
            g = json.loads((runs / f"{mesh.stem}_greedy_{rcc}.json").read_text())
            b = json.loads((runs / f"{mesh.stem}_best_{rcc}.json").read_text())
            within[rcc] += b["gap"] <= 1
            optimal[rcc] += bool(b["optimal"])
            lines.append(f"| {mesh.stem} | {rcc} | {g['n_views']} | {b['n_views']} | {b['lower_bound']} | {b['gap']} | "
                         f"{'yes' if b['optimal'] else 'no'} | {b['seconds']:.1f} | {b['found_by']} |")
    summary = [f"{len(meshes)} meshes done (smallest files first)."]
    summary += [f"RCC {r}: within 1 view of the bound on {within[r]} of {len(meshes)} meshes, proven optimal on "
               f"{optimal[r]}." for r in args.rccs]
    (Path(args.out) / "best.md").write_text(
        "# `--method best` on every shared mesh\n\n"
        f"`python scripts/best_table.py ../shared/meshes --out docs/results --time-limit {args.time_limit:g}` "
        "(sphere:300 at 320x240, surface visibility).\n\n" + "\n".join(summary) + "\n\n" + "\n".join(lines) + "\n")
    print("\n".join(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
