"""``viewplan`` command line: visibility, plan, train, demo, report, bench.

Flags of the job options are derived from :class:`viewplan.spec.JobSpec` (name, default, help);
every command builds a spec and runs it through :mod:`viewplan.pipeline`. Heavy modules are
imported inside the commands, so ``viewplan --help`` starts fast.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from dataclasses import MISSING, fields
from importlib.metadata import entry_points
from pathlib import Path

from .errors import InvalidInputError, ViewplanError
from .spec import JobSpec, spec_from_args

VISIBILITY_OPTIONS = ("cameras", "width", "height", "yfov_deg", "camera", "gsd_mm", "metres_per_unit", "up", "ground",
                      "min_altitude", "gimbal_pitch", "min_clearance", "visibility", "min_pixels", "max_range",
                      "max_incidence_deg", "min_resolution", "jobs")
AGENT_OPTIONS = ("episodes", "seed", "model", "protocol")
TOUR_OPTIONS = ("tour", "tour_start", "tour_closed", "tour_margin", "max_flight_length")
SPEC_FIELDS = {f.name: f for f in fields(JobSpec)}


def flag(name: str) -> str:
    """The CLI flag of a spec field: ``min_pixels`` -> ``--min-pixels`` unless the field names its own."""
    return SPEC_FIELDS[name].metadata.get("flag") or "--" + name.replace("_", "-")


def add_spec_options(p: argparse.ArgumentParser, names, **defaults) -> None:
    """One flag per spec field, typed and defaulted from the spec (``defaults`` override a command's)."""
    for name in names:
        f = SPEC_FIELDS[name]
        default = defaults.get(name, f.default)
        unit = f" [{f.metadata['unit']}]" if f.metadata.get("unit") else ""
        helptext = f"{f.metadata['help']}{unit} (default: {default})"
        if f.type == "bool" and default is True:  # --tour-closed / --tour-open
            off = flag(name).removesuffix("-closed") + "-open"
            p.add_argument(flag(name), dest=name, action="store_true", default=True, help=helptext)
            p.add_argument(off, dest=name, action="store_false", help=f"the opposite of {flag(name)}")
            continue
        if f.type == "bool":
            p.add_argument(flag(name), dest=name, action="store_true", help=helptext)
            continue
        kind = (point if f.type.startswith("tuple") else int if f.type.startswith("int")
                else float if f.type.startswith("float") else str)
        p.add_argument(flag(name), dest=name, type=kind, default=default, help=helptext)


def point(text: str) -> tuple:
    """``x,y,z`` or ``min,max`` -> a tuple of floats (the spec checks how many)."""
    try:
        return tuple(float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None


def progress_bar(desc: str, total: int | None = None, unit: str = "view"):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, dynamic_ncols=True, leave=False)


class Bars:
    """Pipeline progress events as tqdm bars on stderr: views rendered, then episodes trained."""

    def __init__(self, name: str):
        self.name, self.bar, self.stage = name, None, None

    def __call__(self, event: dict) -> None:
        stage = event["stage"]
        done = event.get("done", event.get("episode", 0))
        total = event.get("total") or None
        if stage != self.stage:
            self.close()
            unit = "view" if stage == "visibility" else "ep"
            desc = f"rendering {self.name}" if stage == "visibility" else "planning"
            self.bar, self.stage = progress_bar(desc, total, unit), stage
        if event.get("best_views") and (event.get("episode") or not event.get("total")):  # agents, or best
            self.bar.set_postfix(views=event["current_views"], best=event["best_views"], refresh=False)
        self.bar.update(done - self.bar.n)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def run_spec(spec: JobSpec):
    """:func:`viewplan.pipeline.run` with progress bars on stderr."""
    from . import pipeline

    bars = Bars(mesh_label(spec))
    try:
        return pipeline.run(spec, bars)
    finally:
        bars.close()


def mesh_label(spec: JobSpec) -> str:
    """How progress bars name the spec's mesh: a Mesh's name, else the file's stem."""
    return getattr(spec.mesh, "name", None) or Path(str(spec.mesh)).stem


def cmd_visibility(args) -> int:
    from . import batch, pipeline
    from . import mesh as vm
    from . import visibility as vv

    spec = spec_from_args(args, visibility_only=True)
    mesh = vm.load(args.mesh)
    info = mesh.summary()
    print(f"{mesh.name}: {info['faces']} faces ({info['degenerate_faces']} degenerate, never counted), "
          f"{info['border_edges']} border and {info['non_manifold_edges']} non-manifold edges")
    executor = batch.executor_for(args.ray)
    result = None
    if executor is None:
        result = run_spec(spec.replace(mesh=mesh))
        vis = result.visibility
    else:
        bars = Bars(mesh.name)
        try:
            vis = pipeline.visibility(spec.replace(mesh=mesh), bars, executor=executor)
        finally:
            bars.close()
    vv.save(vis, args.out)
    if result is not None and result.scene:
        print(scene_line(result.scene))
    s = pipeline.coverage_summary(vis)
    print(f"{vis.mesh.name}: {s['faces']} faces, {s['views']} views ({vis.settings.mode} visibility), "
          f"{s['faces_per_view']:.0f} faces/view on average, {s['coverable_faces']} faces coverable "
          f"({s['coverable_area_fraction']:.1%} of the area) -> {args.out}")
    return 0


def cmd_plan(args) -> int:
    result = run_spec(spec_from_args(args, mesh=args.input))
    if args.picture:
        from . import draw

        draw(result, args.picture)
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        print(summary(result.plan))
        if result.scene:
            print(scene_line(result.scene))
    return 0


def scene_line(scene: dict) -> str:
    """The scene frame and the candidates it dropped, in words."""
    text = f"  scene: up {scene['up']} ({scene['up_source']})"
    if scene["ground"] is not None:
        lo, hi = scene["gimbal_pitch"]
        text += (f", ground {scene['ground']:g}, min altitude {scene['min_altitude']:g}, gimbal pitch "
                 f"{lo:g}..{hi:g} degrees")
    dropped = {why.replace("_", " "): n for why, n in scene["dropped"].items() if n}
    if dropped:
        text += "; dropped " + ", ".join(f"{n} candidates {why}" for why, n in dropped.items())
    return text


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
    from . import pipeline
    from .rl import planning

    spec = spec_from_args(args, mesh=args.input)
    bars = Bars(mesh_label(spec))
    try:
        vis = pipeline.visibility(spec, bars)
    finally:
        bars.close()
    result = planning.train_and_save(pipeline.instance_of(vis), spec.method, spec.rcc, args.out,
                                     episodes=spec.episodes, seed=spec.seed, model=spec.model, progress=True)
    print(f"{spec.method}: {result['episodes']} episodes, {result['ms_per_episode']:.2f} ms/episode, "
          f"best episode {result['best_views']} views -> {args.out}")
    return 0


def cmd_batch(args) -> int:
    from . import batch

    base = spec_from_args(args, mesh=None)
    rows = batch.run(args.source, args.out, base, args.rccs, args.methods, args.seeds, batch.executor_for(args.ray))
    failed = [r for r in rows if r["error"]]
    print(f"batch: {len(rows)} jobs, {len(failed)} failed -> {Path(args.out) / 'summary.md'}")
    return 1 if failed else 0


def cmd_demo(args) -> int:
    from . import mesh as vm
    from . import pipeline
    from .report import pictures

    mesh = vm.builtin("two-boxes")
    base = JobSpec(mesh=mesh, cameras="surface:100", width=320, height=240, jobs=1)  # close-up views:
    vis = run_spec(base.replace(visibility_only=True)).visibility  # greedy is measurably suboptimal here
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    print(f"demo mesh {mesh.name!r}: {mesh.n_faces} faces, {vis.n_views} candidate views (surface:100, 320x240, "
          f"{vis.settings.mode} visibility)")
    specs = [base.replace(method=m) for m in ("greedy", "alternating", "textbook-greedy", "exact")]
    specs.append(base.replace(method="td", episodes=args.episodes))
    plans = [pipeline.plan(s, vis).plan for s in specs]
    for p in plans:
        print(summary(p))
    best = min(plans, key=lambda p: p.n_views)
    seen = vis.seen()
    png = pictures.coverage_render(mesh, seen, vis.cameras, best.views, out / "coverage.png")
    pictures.multiplicity_render(mesh, seen, plans[0].views, out / "greedy_overlap.png")
    (out / "plans.json").write_text(json.dumps([p.to_dict() for p in plans], indent=1))
    print(f"pictures: {png} (best plan, {best.method}), {out / 'greedy_overlap.png'}; plans: {out / 'plans.json'}")
    return 0


def cmd_export(args) -> int:
    from . import waypoints

    try:
        plan = json.loads(Path(args.plan).read_text())
    except (OSError, ValueError) as exc:
        raise InvalidInputError(f"cannot read a plan JSON from {args.plan}: {exc.__class__.__name__}", "plan") from None
    files = waypoints.write_with_options(plan, args)
    n = len(waypoints.waypoints(plan, args.axes))
    print(f"{n} waypoints -> {', '.join(map(str, files))}")
    return 0


def cmd_report(args) -> int:
    from .report import experiments
    from .report.settings import ReportSpec, episodes_for

    spec = ReportSpec(base=spec_from_args(args, visibility_only=True), methods=tuple(args.methods),
                      paper_rcc=args.paper_rcc, episodes_for=episodes_for(args.episodes_for),
                      fig8_rccs=tuple(args.fig8_rccs), fig8_episodes=args.fig8_episodes,
                      fig8_time_limit=args.fig8_time_limit)
    if args.from_results:
        return experiments.merge(args.from_results, args.out, spec.methods)
    if not args.inputs:
        raise InvalidInputError("give mesh files or folders, or --from-results", "inputs")
    return experiments.run(spec, args.inputs, args.out, args.resume, args.ray)


def cmd_bench(args) -> int:
    from . import bench

    return bench.run(args)


def build_parser() -> argparse.ArgumentParser:
    from . import waypoints
    from .report.settings import REPORT_DEFAULTS, ReportSpec

    parser = argparse.ArgumentParser(prog="viewplan", description="Rendering-based view planning (Kaba et al. 2017)")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("visibility", help="render the views x faces visibility matrix")
    p.add_argument("mesh")
    add_spec_options(p, VISIBILITY_OPTIONS)
    p.add_argument("--out", required=True, help="output .npz (docs/formats.md)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="render in shards on a Ray cluster: host:port, auto, or local (one started here)")
    p.set_defaults(func=cmd_visibility)

    p = sub.add_parser("batch", help="one job spec over many meshes and a grid of RCCs, methods, seeds")
    p.add_argument("source", help="a mesh folder or file, or a job spec .json (JobSpec fields; mesh: a folder)")
    p.add_argument("--out", required=True, help="folder: jobs/KEY.json per job, summary.csv, summary.md")
    add_spec_options(p, VISIBILITY_OPTIONS + ("method", "rcc", "time_limit", "episodes", "seed"))
    p.add_argument("--rccs", type=float, nargs="*", default=[], help="grid of RCCs (default: --rcc)")
    p.add_argument("--methods", nargs="*", default=[], help="grid of methods (default: --method)")
    p.add_argument("--seeds", type=int, nargs="*", default=[], help="grid of seeds (default: --seed)")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="run the jobs as tasks on a Ray cluster: host:port, auto, or local (one started here)")
    p.set_defaults(func=cmd_batch)

    p = sub.add_parser("plan", help="plan views")
    p.add_argument("input", help="mesh file or visibility .npz")
    add_spec_options(p, VISIBILITY_OPTIONS + ("method", "rcc", "time_limit", "prune", "views_per_face", "beam_width",
                                              "start", "plots") + AGENT_OPTIONS + TOUR_OPTIONS)
    p.add_argument("--json", action="store_true")
    p.add_argument("--picture", default=None, help="write the coverage picture (with the tour) to this PNG")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("train", help="train an RL agent")
    p.add_argument("input", help="mesh file or visibility .npz")
    add_spec_options(p, VISIBILITY_OPTIONS + ("method", "rcc") + AGENT_OPTIONS, method="td")
    p.add_argument("--out", required=True, help="model file (.npz)")
    p.set_defaults(func=cmd_train)

    p = sub.add_parser("export", help="write a plan's waypoints as csv, json, kml, mavlink, qgc or gltf")
    p.add_argument("plan", help="a plan JSON (viewplan plan --json)")
    for flag, options in waypoints.OPTIONS.items():
        p.add_argument(flag, **options)
    p.set_defaults(func=cmd_export)

    p = sub.add_parser("demo", help="plan a built-in mesh end to end and write pictures")
    p.add_argument("--out", default="viewplan-demo")
    p.add_argument("--episodes", type=int, default=300)
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("report", help="Table 1 and Figures 5, 7, 8 of the paper on a set of meshes")
    report = {f.name: f.default for f in fields(ReportSpec) if f.default is not MISSING}
    p.add_argument("inputs", nargs="*", help="mesh files or folders of meshes")
    p.add_argument("--out", required=True)
    p.add_argument("--from-results", nargs="+", default=None, metavar="RESULTS_JSON",
                   help="only rebuild table and figures from earlier runs' results.json")
    add_spec_options(p, VISIBILITY_OPTIONS + ("rcc", "episodes", "seed", "time_limit"), **REPORT_DEFAULTS)
    p.add_argument("--methods", nargs="+", default=list(report["methods"]),
                   help="planning methods; AGENT:paper plans with the paper's protocol")
    p.add_argument("--paper-rcc", action="store_true",
                   help="RCC 0.99 for the paper's first group of objects, 1.0 for the rest (MANIFEST.tsv 'object')")
    p.add_argument("--episodes-for", nargs="*", default=[], metavar="NAME=N",
                   help="episodes per agent on the mesh of that file stem (others: --episodes)")
    p.add_argument("--fig8-rccs", type=float, nargs="*", default=list(report["fig8_rccs"]),
                   help="RCCs Figure 8 re-plans every method at")
    p.add_argument("--fig8-episodes", type=int, default=report["fig8_episodes"],
                   help="episodes per agent at each Figure 8 RCC")
    p.add_argument("--fig8-time-limit", type=float, default=report["fig8_time_limit"],
                   help="seconds of the exact solver at each Figure 8 RCC")
    p.add_argument("--ray", default=None, metavar="ADDRESS",
                   help="each mesh a task on a Ray cluster: host:port, auto, or local (one started here)")
    p.add_argument("--resume", action="store_true",
                   help="keep the meshes already in OUT/results.json and run the rest")
    p.set_defaults(func=cmd_report)

    p = sub.add_parser("bench", help="print speed figures")
    bsub = p.add_subparsers(dest="what", required=True)
    b = bsub.add_parser("visibility", help="renderer views/s (1 and N processes) beside a ray caster")
    b.add_argument("mesh")
    add_spec_options(b, VISIBILITY_OPTIONS)
    b.add_argument("--views", type=int, default=None, help="render only the first N cameras")
    small = {"cameras": "sphere:300", "width": 320, "height": 240}
    b = bsub.add_parser("nbv")
    b.add_argument("input", nargs="?", default=None, help="mesh or .npz (default: a generated 100K-face mesh)")
    add_spec_options(b, VISIBILITY_OPTIONS, **small)
    b = bsub.add_parser("rl")
    b.add_argument("input", nargs="?", default=None)
    add_spec_options(b, VISIBILITY_OPTIONS, **small)
    b.add_argument("--episodes", type=int, default=2000)
    b = bsub.add_parser("branch", help="the branch and bound's search on 1 and N threads")
    b.add_argument("input", help="mesh or .npz")
    add_spec_options(b, VISIBILITY_OPTIONS + ("rcc", "time_limit"), **small)
    b.add_argument("--k", type=int, required=True, help="views the search asks about")
    b.add_argument("--threads", type=int, default=2, help="threads sharing the search (default 2)")
    b = bsub.add_parser("batch", help="a batch in one process against the same batch on Ray")
    add_spec_options(b, VISIBILITY_OPTIONS + ("method", "rcc", "time_limit"), **small)
    b.add_argument("--meshes", type=int, default=8)
    b.add_argument("--ray", default="local", metavar="ADDRESS", help="host:port, auto, or local (default)")
    p.set_defaults(func=cmd_bench)

    # Other layers add commands (``serve`` from viewplan_server) without this package importing them.
    for entry in entry_points(group="viewplan.commands"):
        entry.load()(sub)
    return parser


#: A value that argparse would take for a flag (it starts with '-'): numbers separated by commas.
_NUMBERS = re.compile(r"-[0-9.]+(,-?[0-9.]+)+")


def joined(argv: list[str]) -> list[str]:
    """``--gimbal-pitch -90,30`` as ``--gimbal-pitch=-90,30``: the value of a flag that takes several
    numbers would otherwise be read as a flag when it starts with a minus sign."""
    several = {flag(f.name) for f in fields(JobSpec) if str(f.type).startswith("tuple")}
    out = []
    for arg in argv:
        if out and out[-1] in several and _NUMBERS.fullmatch(arg):
            out[-1] += "=" + arg
        else:
            out.append(arg)
    return out


def main(argv=None) -> int:
    args = build_parser().parse_args(joined(list(sys.argv[1:] if argv is None else argv)))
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

