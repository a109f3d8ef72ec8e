"""``viewplan`` command line: visibility, plan, train, demo, bench."""

from __future__ import annotations

import argparse
import json
import sys
from importlib.metadata import entry_points
from pathlib import Path

from . import cameras as vc
from . import mesh as vm
from . import visibility as vv
from .coverage import Instance
from .errors import InvalidInputError, ViewplanError
from .report.experiments import FIG8_RCCS, TABLE_METHODS


def progress_bar(desc: str, total: int | None = None, unit: str = "view"):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True, leave=False)


def _view_progress(desc: str):
    bar = progress_bar(desc)

    def update(done, total):
        bar.total = total
        bar.update(done - bar.n)
        if done == total:
            bar.close()

    return update


def add_visibility_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--cameras", default="sphere:100", help="sphere:N | hemisphere:N | surface:N | cameras.json")
    p.add_argument("--width", type=int, default=vc.DEFAULT_WIDTH)
    p.add_argument("--height", type=int, default=vc.DEFAULT_HEIGHT)
    p.add_argument("--yfov", type=float, default=vc.DEFAULT_YFOV_DEG, help="vertical field of view, degrees")
    p.add_argument("--min-pixels", type=int, default=1, help="pixels a face needs to count as seen")
    p.add_argument("--max-range", type=float, default=None, help="max camera-to-face distance")
    p.add_argument("--max-incidence", type=float, default=None, help="max viewing angle to the normal, degrees")


def visibility_for(args, mesh: vm.Mesh) -> vv.Visibility:
    cams = vc.generate(args.cameras, mesh, args.width, args.height, args.yfov)
    settings = vv.Settings(args.min_pixels, args.max_range, args.max_incidence)
    return vv.cached(mesh, cams, settings, progress=_view_progress(f"rendering {mesh.name}"))


def load_input(args) -> vv.Visibility:
    """INPUT is a visibility .npz or a mesh (visibility computed and cached)."""
    path = Path(args.input)
    if path.suffix.lower() == ".npz":
        return vv.load(path)
    return visibility_for(args, vm.load(path))


def cmd_visibility(args) -> int:
    mesh = vm.load(args.mesh)
    info = mesh.summary()
    print(f"{mesh.name}: {info['faces']} faces ({info['degenerate_faces']} degenerate, never counted), "
          f"{info['border_edges']} border and {info['non_manifold_edges']} non-manifold edges")
    vis = visibility_for(args, mesh)
    vv.save(vis, args.out)
    per_view = vis.faces_per_view()
    inst = Instance(vis.mesh, vis.seen())
    print(f"{vis.mesh.name}: {vis.mesh.n_faces} faces, {vis.n_views} views, "
          f"{per_view.mean():.0f} faces/view on average, {inst.coverable.sum()} faces coverable "
          f"({inst.coverable_area / vis.mesh.face_areas.sum():.1%} of the area) -> {args.out}")
    return 0


def _agent_options(args) -> dict:
    opts = {"progress": True}  # episodes, current and best views on stderr
    for key in ("episodes", "seed", "model", "plots", "start"):
        value = getattr(args, key, None)
        if value is not None:
            opts[key] = value
    return opts


def cmd_plan(args) -> int:
    from . import planners

    vis = load_input(args)
    inst = Instance(vis.mesh, vis.seen())
    name, _ = planners.parse_method(args.method)
    options = _agent_options(args) if name in planners.AGENTS else {}
    p = planners.plan(inst, args.method, args.rcc, time_limit=args.time_limit, prune_views=args.prune, **options)
    p.mesh_hash, p.camera_hash = vis.mesh.hash, vis.cameras.hash
    if args.json:
        print(json.dumps(p.to_dict()))
    else:
        print(summary(p))
    return 0


def summary(p) -> str:
    lines = [f"{p.method}: {p.n_views} views of {p.n_candidates} candidates, coverage {p.coverage:.4f} "
             f"(RCC {p.rcc}), {p.seconds:.2f} s", f"  views: {p.views}"]
    if p.lambdas is not None:
        lines.append(f"  lambdas: {p.lambdas}")
    if p.lower_bound is not None:
        lines.append(f"  lower bound {p.lower_bound} ({'optimal' if p.optimal else 'not proven optimal'}), "
                     f"LP bound {p.lp_bound:.2f}")
    if p.source:
        lines.append(f"  source: {p.source}")
    lines += [f"  note: {t}" for t in p.trace]
    return "\n".join(lines)


def cmd_train(args) -> int:
    from .rl import planning

    vis = load_input(args)
    inst = Instance(vis.mesh, vis.seen())
    result = planning.train_and_save(inst, args.method, args.rcc, args.out, **_agent_options(args))
    print(f"{args.method}: {result['episodes']} episodes, {result['ms_per_episode']:.2f} ms/episode, "
          f"best episode {result['best_views']} views -> {args.out}")
    return 0


def cmd_demo(args) -> int:
    from . import planners
    from .report import pictures

    mesh = vm.builtin("two-boxes")
    cams = vc.generate("surface:100", mesh, 320, 240)  # close-up views: greedy is measurably suboptimal
    vis = vv.cached(mesh, cams, progress=_view_progress("rendering the demo mesh"))
    inst = Instance(mesh, vis.seen())
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"demo mesh {mesh.name!r}: {mesh.n_faces} faces, {len(cams)} candidate views (surface:100, 320x240)")
    plans = [planners.plan(inst, m, 1.0) for m in ("greedy", "alternating", "textbook-greedy", "exact")]
    plans.append(planners.plan(inst, "td", 1.0, episodes=args.episodes, seed=0))
    for p in plans:
        print(summary(p))
    best = min(plans, key=lambda p: p.n_views)
    png = pictures.coverage_render(mesh, vis.seen(), cams, best.views, out / "coverage.png")
    pictures.multiplicity_render(mesh, vis.seen(), plans[0].views, out / "greedy_overlap.png")
    (out / "plans.json").write_text(json.dumps([p.to_dict() for p in plans], indent=1))
    print(f"pictures: {png} (best plan, {best.method}), {out / 'greedy_overlap.png'}; plans: {out / 'plans.json'}")
    return 0


def cmd_report(args) -> int:
    from .report import experiments

    if args.from_results:
        return experiments.merge(args)
    if not args.inputs:
        raise InvalidInputError("give mesh files or folders, or --from-results", "inputs")
    return experiments.run(args)


def cmd_bench(args) -> int:
    from . import bench

    return bench.run(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="viewplan", description="Rendering-based view planning (Kaba et al. 2017)")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("visibility", help="render the views x faces visibility matrix")
    p.add_argument("mesh")
    add_visibility_options(p)
    p.add_argument("--out", required=True, help="output .npz (docs/formats.md)")
    p.set_defaults(func=cmd_visibility)

    for name, func, helptext in (("plan", cmd_plan, "plan views"), ("train", cmd_train, "train an RL agent")):
        p = sub.add_parser(name, help=helptext)
        p.add_argument("input", help="mesh file or visibility .npz")
        add_visibility_options(p)
        p.add_argument("--method", default="greedy" if name == "plan" else "td")
        p.add_argument("--rcc", type=float, default=1.0, help="relative coverage criterion in (0, 1]")
        p.add_argument("--episodes", type=int, default=None)
        p.add_argument("--seed", type=int, default=None)
        p.add_argument("--model", default=None, help="load an agent model (.npz)")
        p.add_argument("--plots", default=None, help="write learning-curve plots to this folder")
        p.set_defaults(func=func)
        if name == "plan":
            p.add_argument("--start", choices=("rollout", "value"), default=None,
                           help="agents' start view: best rollout over all starts, or the paper's highest value")
            p.add_argument("--time-limit", type=float, default=60.0, help="seconds for the exact solver")
            p.add_argument("--prune", action="store_true", help="drop views whose removal keeps the RCC")
            p.add_argument("--json", action="store_true")
        else:
            p.add_argument("--out", required=True)

    p = sub.add_parser("demo", help="plan a built-in mesh end to end and write pictures")
    p.add_argument("--out", default="viewplan-demo")
    p.add_argument("--episodes", type=int, default=300)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("report", help="Table 1 and Figures 5, 7, 8 of the paper on a set of meshes")
    p.add_argument("inputs", nargs="*", help="mesh files or folders of meshes")
    p.add_argument("--out", required=True)
    p.add_argument("--from-results", nargs="+", default=None, metavar="RESULTS_JSON",
                   help="only rebuild table and figures from earlier runs' results.json")
    add_visibility_options(p)
    p.set_defaults(cameras="sphere:300", width=320, height=240)
    p.add_argument("--rcc", type=float, default=1.0)
    p.add_argument("--episodes", type=int, default=2000)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--methods", nargs="+", default=list(TABLE_METHODS))
    p.add_argument("--time-limit", type=float, default=60.0, help="exact solver, Table 1")
    p.add_argument("--fig8-rccs", type=float, nargs="*", default=list(FIG8_RCCS))
    p.add_argument("--fig8-episodes", type=int, default=300)
    p.add_argument("--fig8-time-limit", type=float, default=10.0)
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("bench", help="print speed figures")
    bsub = p.add_subparsers(dest="what", required=True)
    b = bsub.add_parser("visibility")
    b.add_argument("mesh")
    add_visibility_options(b)
    b.add_argument("--views", type=int, default=None, help="render only the first N cameras")
    b = bsub.add_parser("nbv")
    b.add_argument("input", nargs="?", default=None, help="mesh or .npz (default: a generated 100K-face mesh)")
    add_visibility_options(b)
    b.set_defaults(cameras="sphere:300", width=320, height=240)
    b = bsub.add_parser("rl")
    b.add_argument("input", nargs="?", default=None)
    add_visibility_options(b)
    b.set_defaults(cameras="sphere:300", width=320, height=240)
    b.add_argument("--episodes", type=int, default=2000)
    p.set_defaults(func=cmd_bench)

    # Other layers add commands (``serve`` from viewplan_server) without this package importing them.
    for entry in entry_points(group="viewplan.commands"):
        entry.load()(sub)
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except InvalidInputError as exc:
        print(f"viewplan: invalid input: {exc}", file=sys.stderr)
        return 2
    except ViewplanError as exc:
        print(f"viewplan: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

