"""``viewplan bench ...``: speed figures, each beside a reference measured in the same run."""

from __future__ import annotations

import time

import numpy as np

from . import cameras as vc
from . import mesh as vm
from .coverage import Instance


def run(args) -> int:
    return {"visibility": bench_visibility, "nbv": bench_nbv, "rl": bench_rl}[args.what](args)


def bench_visibility(args) -> int:
    """Renderer views/s vs an Embree ray caster over the same pixel centres, and their agreement."""
    import trimesh
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    from .render import IdRenderer

    mesh = vm.load(args.mesh)
    cams = vc.generate(args.cameras, mesh, args.width, args.height, args.yfov)
    n = min(len(cams), args.views or len(cams))
    with IdRenderer(mesh, cams.width, cams.height) as r:
        r.face_pixels(cams, 0)  # warm-up: shader compilation
        t = time.perf_counter()
        ours = [set(np.flatnonzero(r.face_pixels(cams, i)).tolist()) for i in range(n)]
        render_s = time.perf_counter() - t
    caster = RayMeshIntersector(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False))
    t = time.perf_counter()
    theirs = []
    for i in range(n):
        origin, dirs = cams.pixel_rays(i)
        hit = caster.intersects_first(np.broadcast_to(origin, dirs.shape), dirs)
        theirs.append(set(np.unique(hit[hit >= 0]).tolist()))
    ray_s = time.perf_counter() - t
    jac = [len(a & b) / max(len(a | b), 1) for a, b in zip(ours, theirs, strict=True)]
    print(f"mesh {mesh.name}: {mesh.n_faces} faces, {n} views at {cams.width}x{cams.height}")
    print(f"renderer (OSMesa ID buffer): {n / render_s:8.1f} views/s  ({1000 * render_s / n:.1f} ms/view)")
    print(f"embree ray caster:           {n / ray_s:8.1f} views/s  ({1000 * ray_s / n:.1f} ms/view)")
    print(f"speed ratio renderer/ray caster: {ray_s / render_s:.2f}x")
    print(f"face-set agreement (Jaccard): mean {np.mean(jac):.4f}, min {np.min(jac):.4f}")
    return 0


def _instance(args) -> Instance:
    from . import visibility as vv
    from .cli import load_input

    if args.input is None:
        import trimesh

        # 102,400 faces: two spheres (81,920 + 20,480 faces) that partly hide each other
        big = trimesh.creation.icosphere(subdivisions=6, radius=1.0)
        small = trimesh.creation.icosphere(subdivisions=5, radius=0.4).apply_translation([1.6, 0, 0])
        mesh = vm.from_trimesh(trimesh.util.concatenate([big, small]), "two-spheres")
        cams = vc.generate(args.cameras, mesh, args.width, args.height, args.yfov)
        vis = vv.cached(mesh, cams)
    else:
        vis = load_input(args)
    return Instance(vis.mesh, vis.seen())


def bench_nbv(args) -> int:
    """Time one NBV step (score all candidates + add the best) on a large instance."""
    from .planners import greedy

    inst = _instance(args)
    t = time.perf_counter()
    inst.view_edge_positions  # noqa: B018 -- one-off precomputation, timed on its own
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
