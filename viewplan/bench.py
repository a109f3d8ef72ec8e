"""``viewplan bench ...``: speed figures, each beside a reference measured in the same run."""

from __future__ import annotations

import time

import numpy as np

from . import cameras as vc
from . import mesh as vm
from .coverage import Instance


def run(args) -> int:
    if args.what == "scale":
        from . import bench_scale

        return bench_scale.run(args)
    return {"visibility": bench_visibility, "nbv": bench_nbv, "rl": bench_rl, "batch": bench_batch,
            "branch": bench_branch, "viewer": bench_viewer}[args.what](args)


def bench_viewer(args) -> int:
    """Seconds from navigation to the viewer's first frame of a greedy plan on ``args.mesh`` in
    headless Chromium (Playwright, Debian's browser, offline), beside a blank page's load in the same
    browser; the best of ``args.repeat`` loads each."""
    import tempfile
    from pathlib import Path

    from playwright.sync_api import sync_playwright

    from . import pipeline, viewer
    from .spec import spec_from_args

    result = pipeline.run(spec_from_args(args, mesh=args.mesh, method="greedy"))
    with tempfile.TemporaryDirectory(prefix="vpviewer-") as tmp:
        page_path = viewer.write(result.visibility, result.to_dict(), Path(tmp) / "plan.html")
        blank = Path(tmp) / "blank.html"
        blank.write_text("<!doctype html><body data-ready='1'></body>")
        times = {}
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path=args.chromium, args=[
                "--no-sandbox", "--enable-unsafe-swiftshader", "--use-angle=swiftshader"])
            context = browser.new_context(offline=True, viewport={"width": 1280, "height": 800})
            for name, path in (("blank page", blank), ("viewer", page_path)):
                best = float("inf")
                for _ in range(args.repeat):
                    page = context.new_page()
                    t = time.perf_counter()
                    page.goto(path.as_uri(), timeout=120_000)
                    page.wait_for_selector("body[data-ready='1']", state="attached", timeout=120_000)
                    best = min(best, time.perf_counter() - t)
                    page.close()
                times[name] = best
            browser.close()
        size = page_path.stat().st_size
    mesh = result.visibility.mesh
    print(f"{mesh.name}: {mesh.n_faces} faces, plan of {result.plan.n_views} views; page {size / 2**20:.1f} MiB")
    for name, sec in times.items():
        print(f"{name:<11} {sec:6.2f} s to its first frame (best of {args.repeat})")
    return 0


def bench_visibility(args) -> int:
    """Views/s of the visibility step in 1 and N processes, the surface test's share, and an Embree
    ray caster over the same pixel centres as the reference; the cache is bypassed
    (:func:`viewplan.visibility.compute` is called directly)."""
    import trimesh
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    from . import solid
    from . import visibility as vv
    from .pipeline import cameras_for
    from .render import IdRenderer, pixel_counts
    from .spec import spec_from_args

    spec = spec_from_args(args, mesh=args.mesh, visibility_only=True)
    mesh = vm.load(args.mesh)
    cams = cameras_for(spec, mesh)
    n = min(len(cams), args.views or len(cams))
    cams = vc.make(cams.position[:n], cams.forward[:n], cams.up[:n], cams.yfov[:n], cams.znear[:n], cams.zfar[:n],
                   cams.width, cams.height)
    settings = spec.settings()
    facing = solid.facing(mesh, cams.position)
    with IdRenderer(mesh, cams.width, cams.height) as r:
        vv.surface_visible(mesh, cams, 0, r.raw_ids(cams, 0))  # warm-up: shader and kernel compilation
        render_s = surface_s = 0.0
        ours = []
        for i in range(n):
            t0 = time.perf_counter()
            raw = r.raw_ids(cams, i, int(facing[i]))
            counts = pixel_counts(raw, mesh.n_faces)
            t1 = time.perf_counter()
            vv.surface_visible(mesh, cams, i, raw)
            surface_s += time.perf_counter() - t1
            render_s += t1 - t0
            ours.append(set(np.flatnonzero(counts).tolist()))
    timings = {}
    for jobs in sorted({1, vv.resolve_jobs(spec.jobs, n)}):
        t = time.perf_counter()
        vv.compute(mesh, cams, settings, jobs=jobs)
        timings[jobs] = time.perf_counter() - t
    caster = RayMeshIntersector(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False))
    t = time.perf_counter()
    theirs = []
    for i in range(n):
        origin, dirs = cams.pixel_rays(i)
        hit = caster.intersects_first(np.broadcast_to(origin, dirs.shape), dirs)
        theirs.append(set(np.unique(hit[hit >= 0]).tolist()))
    ray_s = time.perf_counter() - t
    jac = [len(a & b) / max(len(a | b), 1) for a, b in zip(ours, theirs, strict=True)]
    print(f"mesh {mesh.name}: {mesh.n_faces} faces, {n} views at {cams.width}x{cams.height}, "
          f"{settings.mode} visibility")
    print(f"ID render + read-back + pixel counts: {1000 * render_s / n:7.1f} ms/view")
    print(f"surface test (centroids vs ID image): {1000 * surface_s / n:7.1f} ms/view")
    for jobs, sec in timings.items():
        print(f"visibility, {jobs} process{'es' if jobs > 1 else ''}: {n / sec:8.1f} views/s  "
              f"({ray_s / sec:.2f}x the ray caster)")
    print(f"embree ray caster (pixel centres, 1 process): {n / ray_s:8.1f} views/s")
    print(f"pixel face sets vs ray caster (Jaccard): mean {np.mean(jac):.4f}, min {np.min(jac):.4f}")
    return 0


def _instance(args) -> Instance:
    from . import pipeline
    from .spec import spec_from_args

    spec = spec_from_args(args, mesh=args.input, visibility_only=True)
    if args.input is None:
        import trimesh

        # 102,400 faces: two spheres (81,920 + 20,480 faces) that partly hide each other
        big = trimesh.creation.icosphere(subdivisions=6, radius=1.0)
        small = trimesh.creation.icosphere(subdivisions=5, radius=0.4).apply_translation([1.6, 0, 0])
        spec = spec.replace(mesh=vm.from_trimesh(trimesh.util.concatenate([big, small]), "two-spheres"))
    return pipeline.run(spec).instance


def bench_nbv(args) -> int:
    """Time one NBV step (score all candidates + add the best) on a large instance."""
    from .planners import greedy

    inst = _instance(args)
    t = time.perf_counter()
    inst.edge_candidates  # noqa: B018 -- one-off precomputation (edge incidence), timed on its own
    setup = time.perf_counter() - t
    state = inst.state()
    steps, score_s, add_s = 0, 0.0, 0.0
    while state.coverage < 1.0 - 1e-9:
        t0 = time.perf_counter()
        view, _ = greedy.nbv(state, 0.0 if steps % 2 == 0 else 1.0)
        t1 = time.perf_counter()
        if view < 0:
            break
        state.add(view)
        score_s += t1 - t0
        add_s += time.perf_counter() - t1
        steps += 1
    print(f"{inst.mesh.name}: {inst.mesh.n_faces} faces, {inst.n_views} candidates, nnz {inst.seen.nnz}")
    print(f"setup (edge incidence, once per instance): {setup:.2f} s")
    print(f"{steps} NBV steps: score all candidates {1000 * score_s / steps:.3f} ms/step, "
          f"add view {1000 * add_s / steps:.3f} ms/step, total {1000 * (score_s + add_s) / steps:.3f} ms/step")
    return 0


def bench_rl(args) -> int:
    from .rl import bench as rl_bench

    return rl_bench.run(_instance(args), args.episodes)


def bench_branch(args) -> int:
    """Seconds the branch and bound's search takes to decide whether ``--k`` views reach the RCC,
    on one thread (the reference) and on ``--threads`` sharing it, after a warm-up that compiles
    the kernels; both must give the same answer."""
    import threading

    from .planners import branch

    inst = _instance(args)
    t = time.perf_counter()
    problem = branch.prepare(inst)
    prepare_s = time.perf_counter() - t
    branch.search(problem, 2, args.rcc, float("inf"))

    def timed(threads: int) -> tuple[float, int]:
        helpers = []

        def start(job: branch.Search) -> None:
            for _ in range(threads - 1):
                helpers.append(threading.Thread(target=job.work))
                helpers[-1].start()

        t = time.perf_counter()
        status, _ = branch.search(problem, args.k, args.rcc, t + args.time_limit, on_start=start)
        for helper in helpers:
            helper.join()
        return time.perf_counter() - t, status

    names = {branch.FOUND: "found a plan", branch.NONE: "too few (proven)", branch.STOPPED: "undecided"}
    print(f"{inst.mesh.name}: {len(problem.weights)} face classes, {len(problem.views)} of {inst.n_views} "
          f"views after reductions (set-up {prepare_s:.1f} s); {args.k} views at RCC {args.rcc}")
    one_s, one = timed(1)
    print(f"1 thread:  {one_s:7.2f} s  {names[one]}")
    many_s, many = timed(args.threads)
    print(f"{args.threads} threads: {many_s:7.2f} s  {names[many]}  ({one_s / many_s:.2f}x)")
    return 0 if one == many else 1


def bench_batch(args) -> int:
    """Wall time of one batch over generated meshes in one process, then as tasks of ``--ray`` (by
    default a loopback cluster of this machine's cores, whose start is timed apart); the plans must
    agree. Each run renders afresh (its own empty cache)."""
    import os
    import tempfile
    from pathlib import Path

    import trimesh

    from . import batch
    from .spec import spec_from_args

    base = spec_from_args(args, mesh=None, jobs=1)
    with tempfile.TemporaryDirectory(prefix="vpbench-") as tmp:
        tmp = Path(tmp)
        (tmp / "meshes").mkdir()
        rng = np.random.default_rng(0)
        for k in range(args.meshes):  # bumpy spheres of 20,480 faces, each with a small moon
            ball = trimesh.creation.icosphere(subdivisions=5)
            ball.vertices *= 1 + 0.08 * rng.standard_normal((len(ball.vertices), 1))
            moon = trimesh.creation.icosphere(subdivisions=2, radius=0.3).apply_translation([1.4 + 0.1 * k, 0, 0])
            trimesh.util.concatenate([ball, moon]).export(tmp / "meshes" / f"bumpy{k}.ply")
        runs = {}
        os.environ["VIEWPLAN_CACHE_DIR"] = str(tmp / "cache-local")
        t = time.perf_counter()
        runs["local"] = batch.run(tmp / "meshes", tmp / "local", base, log=lambda line: None)
        local_s = time.perf_counter() - t
        os.environ["VIEWPLAN_CACHE_DIR"] = str(tmp / "cache-ray")  # workers started below inherit it
        t = time.perf_counter()
        executor = batch.executor_for(args.ray)
        start_s = time.perf_counter() - t
        t = time.perf_counter()
        runs["ray"] = batch.run(tmp / "meshes", tmp / "ray", base, executor=executor, log=lambda line: None)
        ray_s = time.perf_counter() - t
    same = [a["n_views"] for a in runs["local"]] == [b["n_views"] for b in runs["ray"]]
    cpus = int(sum(n["Resources"].get("CPU", 0) for n in executor._ray.nodes() if n["Alive"]))
    print(f"batch of {args.meshes} generated meshes (20,480 + 320 faces), {base.cameras} at "
          f"{base.width}x{base.height}, method {base.method}")
    print(f"one process:          {local_s:7.1f} s  ({3600 * args.meshes / local_s:6.0f} jobs/h)")
    print(f"Ray, {cpus} CPUs ({args.ray}): {ray_s:7.1f} s  ({3600 * args.meshes / ray_s:6.0f} jobs/h), "
          f"speed-up {local_s / ray_s:.2f}x; cluster start {start_s:.1f} s")
    print(f"plans identical: {same}")
    return 0 if same else 1
