"""The commands: each builds a JobSpec from its flags and runs it through :mod:`viewplan.pipeline`;
heavy modules are imported inside them, so ``viewplan --help`` starts fast."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

from ..errors import InvalidInputError, ViewplanError
from ..spec import JobSpec, spec_from_args
from .progress import Bars


def run_spec(spec: JobSpec):
    """:func:`viewplan.pipeline.run` with progress bars on stderr."""
    from .. import pipeline

    bars = Bars(mesh_label(spec))
    try:
        return pipeline.run(spec, bars)
    finally:
        bars.close()



def mesh_label(spec: JobSpec) -> str:
    """How progress bars name the spec's mesh: a Mesh's name, else the file's stem."""
    return getattr(spec.mesh, "name", None) or Path(str(spec.mesh)).stem



def cmd_visibility(args) -> int:
    from .. import batch, pipeline
    from .. import mesh as vm
    from .. import visibility as vv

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
    done = vv.cache_path(vis.mesh, vis.cameras, vis.settings, spec.cache_dir)
    if done.is_file():  # the cache holds this very file: copied, not written again (1.4 GB at 1.3M faces)
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(done, args.out)
    else:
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
        from .. import draw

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
    from .. import pipeline
    from ..rl import planning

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
    from .. import batch

    base = spec_from_args(args, mesh=None)
    rows = batch.run(args.source, args.out, base, args.rccs, args.methods, args.seeds, batch.executor_for(args.ray))
    failed = [r for r in rows if r["error"]]
    print(f"batch: {len(rows)} jobs, {len(failed)} failed -> {Path(args.out) / 'summary.md'}")
    return 1 if failed else 0



def cmd_demo(args) -> int:
    from .. import mesh as vm
    from .. import pipeline, viewer
    from ..report import pictures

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
    try:
        page = viewer.write(vis, best.to_dict(), out / "viewer.html")
        print(f"3D viewer (opens offline in a browser): {page.resolve()}")
    except ViewplanError as exc:  # set up without Node.js (scripts/setup.sh --no-viewer)
        print(f"3D viewer: not written ({exc})")
    return 0


def cmd_view(args) -> int:
    import threading

    from .. import viewer
    from .. import visibility as vv

    source = Path(args.input)
    if source.suffix.lower() == ".npz":
        vis, plan = vv.load(source), None
    else:
        try:
            plan = json.loads(source.read_text())
        except (OSError, ValueError) as exc:
            raise InvalidInputError(f"cannot read a plan JSON from {source.name}: {exc.__class__.__name__}",
                                    "input") from None
        if not isinstance(plan, dict) or "views" not in plan:
            raise InvalidInputError(f"{source.name} is not a plan JSON (viewplan plan --json)", "input")
        vis = viewer.visibility_of(plan, args.visibility)
    out = viewer.write(vis, plan, args.out or source.with_suffix(".html").name)
    print(f"{out.resolve()}: {vis.mesh.n_faces} faces, {len(plan['views']) if plan else vis.n_views} views")
    if args.serve:
        server, url = viewer.serve(out)
        print(f"serving on {url} (127.0.0.1 only); Ctrl-C stops", flush=True)
        try:
            threading.Event().wait()
        except KeyboardInterrupt:
            server.shutdown()
    return 0



def cmd_export(args) -> int:
    from .. import waypoints

    try:
        plan = json.loads(Path(args.plan).read_text())
    except (OSError, ValueError) as exc:
        raise InvalidInputError(f"cannot read a plan JSON from {args.plan}: {exc.__class__.__name__}", "plan") from None
    files = waypoints.write_with_options(plan, args)
    n = len(waypoints.waypoints(plan, args.axes))
    print(f"{n} waypoints -> {', '.join(map(str, files))}")
    return 0



def cmd_check_mission(args) -> int:
    from .. import mesh as vm
    from .. import preflight, waypoints

    plan = None
    if args.plan:
        try:
            plan = json.loads(Path(args.plan).read_text())
        except (OSError, ValueError) as exc:
            raise InvalidInputError(f"cannot read a plan JSON from {args.plan}: {exc.__class__.__name__}",
                                    "plan") from None
    unit = args.unit if args.unit is not None else float((plan or {}).get("metres_per_unit") or 1.0)
    takeoff = None if args.takeoff is None else [float(x) for x in args.takeoff.split(",")]
    report = preflight.check(args.mission, vm.load(args.mesh), args.origin, waypoints.axes_of(plan or {}, args.axes),
                             unit, args.min_clearance, args.ground, args.min_altitude, plan, args.autopilot, takeoff,
                             args.rtl_alt)
    if args.json:
        print(json.dumps(report, indent=1))
    else:
        floor = "" if report["lowest_above_floor"] is None else \
            f", lowest {report['lowest_above_floor']:.4g} above the floor"
        views = "" if report["views_photographed"] is None else \
            f", {report['views_photographed']} planned views photographed at their pose"
        print(f"{args.mission}: {report['format']} ({report['autopilot']}), {report['length_m']:.1f} m flown, "
              f"{len(report['photos'])} photos, nearest {report['lowest_clearance']:.4g} to the mesh{floor}{views}")
        for p in report["problems"]:
            print(f"  unsafe: {p}")
        print("safe" if report["safe"] else "UNSAFE")
    return 0 if report["safe"] else 1


def cmd_report(args) -> int:
    from ..report import experiments
    from ..report.settings import ReportSpec, episodes_for

    spec = ReportSpec(base=spec_from_args(args, visibility_only=True), methods=tuple(args.methods),
                      paper_rcc=args.paper_rcc, episodes_for=episodes_for(args.episodes_for),
                      fig8_rccs=tuple(args.fig8_rccs), fig8_episodes=args.fig8_episodes,
                      fig8_time_limit=args.fig8_time_limit)
    if args.from_results:
        return experiments.merge(args.from_results, args.out, spec.methods, experiments.fig8_budget(spec))
    if not args.inputs:
        raise InvalidInputError("give mesh files or folders, or --from-results", "inputs")
    return experiments.run(spec, args.inputs, args.out, args.resume, args.ray)



def cmd_bench(args) -> int:
    from .. import bench

    return bench.run(args)
