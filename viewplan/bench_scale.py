"""``viewplan bench scale``: each step of a job on a generated scan-like mesh of any size, run as the
CLI in its own process, with its wall time and peak memory, beside an Embree ray caster casting
the pixel centres of the same views in the same run."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

#: Seconds between samples of a step's memory (reading a big process's proportional set size costs a few ms).
SAMPLE_S = 0.5


def tree_memory(pid: int) -> int:
    """Bytes resident in process ``pid`` and its descendants, a page shared by n of them counted 1/n
    in each (the proportional set size: forked render processes share the mesh with their parent)."""
    total, stack = 0, [pid]
    while stack:
        p = stack.pop()
        try:
            with open(f"/proc/{p}/smaps_rollup") as f:
                total += next((int(line.split()[1]) * 1024 for line in f if line.startswith("Pss:")), 0)
            for task in os.listdir(f"/proc/{p}/task"):
                with open(f"/proc/{p}/task/{task}/children") as f:
                    stack.extend(int(c) for c in f.read().split())
        except (OSError, ValueError):
            continue
    return total


def measure(cmd: list[str], env: dict) -> tuple[float, int, str]:
    """Run ``cmd``; its wall seconds, the peak of its process tree's memory (:func:`tree_memory`,
    sampled, and never below the main process's own resident peak) and its standard output. A
    failing step raises."""
    t = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    peak = 0
    out: list[str] = []
    reader = threading.Thread(target=lambda: out.append(proc.stdout.read()), daemon=True)
    reader.start()
    while True:
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        peak = max(peak, tree_memory(proc.pid))
        time.sleep(SAMPLE_S)
    seconds = time.perf_counter() - t
    reader.join()
    err = proc.stderr.read()
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd[2:4])} failed ({proc.returncode}): {err.strip()[-2000:]}")
    return seconds, max(peak, usage.ru_maxrss * 1024), "".join(out)


def cast(vis_path: str, n_views: int) -> None:
    """The reference: Embree casting every pixel centre of the first ``n_views`` cameras of a
    visibility file; prints views/s, set-up seconds and the Jaccard index of the faces it hits
    against the faces owning pixels in the file (the pixel rule), as JSON."""
    import trimesh
    from trimesh.ray.ray_pyembree import RayMeshIntersector

    from . import visibility as vv

    vis = vv.load(vis_path)
    cams, mesh = vis.cameras, vis.mesh
    t = time.perf_counter()
    caster = RayMeshIntersector(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False))
    origin, dirs = cams.pixel_rays(0)
    caster.intersects_first(np.broadcast_to(origin, dirs[:8].shape), dirs[:8])  # builds the BVH
    setup = time.perf_counter() - t
    n = min(n_views, len(cams))
    jaccard = []
    t = time.perf_counter()
    hits = []
    for i in range(n):
        origin, dirs = cams.pixel_rays(i)
        hit = caster.intersects_first(np.broadcast_to(origin, dirs.shape), dirs)
        hits.append(np.unique(hit[hit >= 0]))
    seconds = time.perf_counter() - t
    px = vis.pixels
    for i, theirs in enumerate(hits):
        row = slice(px.indptr[i], px.indptr[i + 1])
        ours = np.asarray(px.indices[row])[np.asarray(px.data[row]) > 0]
        union = len(np.union1d(ours, theirs))
        jaccard.append(len(np.intersect1d(ours, theirs)) / max(union, 1))
    print(json.dumps({"views_per_s": n / seconds, "views": n, "setup_s": setup,
                      "jaccard_mean": float(np.mean(jaccard)), "jaccard_min": float(np.min(jaccard))}))


def run(args) -> int:
    from . import shapes
    from .planners.bounds import counting

    with tempfile.TemporaryDirectory(prefix="vpscale-") as tmp:
        work = Path(args.keep or tmp)
        work.mkdir(parents=True, exist_ok=True)
        env = {**os.environ, "VIEWPLAN_CACHE_DIR": str(work / "cache"), "PYTHONUNBUFFERED": "1"}
        t = time.perf_counter()
        mesh = shapes.rough_sphere(args.faces, seed=args.seed, noise=args.noise)
        mesh_path = work / f"{mesh.name}.ply"
        _write_ply(mesh, mesh_path)
        print(f"mesh: {mesh.n_faces} faces, {len(mesh.vertices)} vertices, noise {args.noise:g} "
              f"({time.perf_counter() - t:.1f} s to make); {args.views} views at {args.width}x{args.height}, "
              f"surface visibility; peak memory is the process tree's proportional set size", flush=True)
        cli = [sys.executable, "-m", "viewplan.cli"]
        vis_path = work / "visibility.npz"
        results = {"faces": mesh.n_faces, "views": args.views, "width": args.width, "height": args.height,
                   "noise": args.noise, "steps": {}}

        def step(name: str, cmd: list[str], describe) -> dict:
            seconds, peak, out = measure(cmd, env)
            row = {"seconds": seconds, "peak_bytes": peak, **describe(out)}
            results["steps"][name] = row
            print(f"{name:<22} {seconds:8.1f} s  peak {peak / 2**30:6.2f} GiB  {row.get('note', '')}", flush=True)
            if args.out:
                Path(args.out).write_text(json.dumps(results, indent=1))
            return row

        jobs = [] if args.jobs is None else ["--jobs", str(args.jobs)]
        step("visibility", cli + ["visibility", str(mesh_path), "--cameras", f"sphere:{args.views}", "--width",
                                  str(args.width), "--height", str(args.height), "--out", str(vis_path)] + jobs,
             lambda out: {"note": out.strip().splitlines()[-1][:160] if out.strip() else ""})
        vis_row = results["steps"]["visibility"]
        vis_row["views_per_s"] = args.views / vis_row["seconds"]
        ref = step("ray caster", [sys.executable, "-c", f"from viewplan.bench_scale import cast; "
                                  f"cast({str(vis_path)!r}, {args.reference_views})"],
                   lambda out: json.loads(out.strip().splitlines()[-1]))
        ratio = vis_row["views_per_s"] / ref["views_per_s"]
        ref["note"] = (f"{ref['views_per_s']:.2f} views/s on {ref['views']} views (BVH {ref['setup_s']:.1f} s); "
                       f"visibility {vis_row['views_per_s']:.2f} views/s = {ratio:.2f}x; pixel face sets vs its "
                       f"hits: Jaccard mean {ref['jaccard_mean']:.4f}, min {ref['jaccard_min']:.4f}")
        print(f"{'':<22} {ref['note']}", flush=True)
        from . import pipeline
        from . import visibility as vv

        inst = pipeline.instance_of(vv.load(vis_path))
        bound = {rcc: counting(inst, rcc) for rcc in (0.99, 1.0)}
        del inst  # the steps below are measured apart: this process holds no matrix meanwhile
        for rcc in (0.99, 1.0):
            step(f"greedy rcc {rcc:g}", cli + ["plan", str(vis_path), "--method", "greedy", "--rcc", str(rcc),
                                                "--json"], lambda out, rcc=rcc: _plan_row(out, bound[rcc]))
        step(f"best rcc 0.99 {args.time_limit:g} s", cli + ["plan", str(vis_path), "--method", "best", "--rcc", "0.99",
                                                       "--time-limit", str(args.time_limit), "--json"],
             lambda out: _plan_row(out, bound[0.99]))
    return 0


def _plan_row(out: str, counting_bound: int) -> dict:
    d = json.loads(out.strip().splitlines()[-1])
    row = {"n_views": d["n_views"], "coverage": d["coverage"], "plan_seconds": d["seconds"],
           "lower_bound": d.get("lower_bound"), "counting_bound": counting_bound}
    bound = f", lower bound {row['lower_bound']}" if row["lower_bound"] is not None else ""
    row["note"] = (f"{row['n_views']} views, coverage {row['coverage']!r}{bound} (counting bound {counting_bound}); "
                   f"planning {row['plan_seconds']:.1f} s of it")
    return row


def _write_ply(mesh, path: Path) -> None:
    """A binary little-endian PLY of float64 vertices, written straight from the arrays (trimesh writes
    float32, which would move the generated vertices)."""
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(mesh.vertices)}\n"
              "property float64 x\nproperty float64 y\nproperty float64 z\n"
              f"element face {mesh.n_faces}\nproperty list uint8 int32 vertex_indices\nend_header\n")
    faces = np.empty(mesh.n_faces, dtype=[("n", "u1"), ("v", "<i4", 3)])
    faces["n"], faces["v"] = 3, mesh.faces
    with open(path, "wb") as f:
        f.write(header.encode())
        f.write(np.ascontiguousarray(mesh.vertices, dtype="<f8").tobytes())
        f.write(faces.tobytes())
