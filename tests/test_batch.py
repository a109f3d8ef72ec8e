"""``viewplan batch`` and sharded rendering, in one process (the executor interface Ray plugs into)."""

import json
import subprocess
import sys

import trimesh

from viewplan import batch, pipeline
from viewplan import cameras as vc
from viewplan import mesh as vm
from viewplan import visibility as vv
from viewplan.spec import JobSpec

SMALL = ["--cameras", "sphere:16", "--width", "64", "--height", "48", "--jobs", "1"]


def test_sharded_rendering_merges_rows_in_camera_order():
    mesh = vm.from_trimesh(trimesh.creation.icosphere(subdivisions=3))
    cams = vc.generate("sphere:40", mesh, 64, 48)

    class Reversed(batch.Sequential):  # finishes the last shard first, as a cluster may
        def map(self, fn, args_list):
            yield from reversed(list(super().map(fn, args_list)))

    local = vv.compute(mesh, cams)
    for executor in (batch.Sequential(), Reversed()):
        sharded = vv.compute(mesh, cams, executor=executor)
        assert (sharded.pixels != local.pixels).nnz == 0 and sharded.pixels.shape == local.pixels.shape


def test_batch_matches_one_by_one_reports_failures_and_resumes(tmp_path, monkeypatch):
    monkeypatch.setenv("VIEWPLAN_CACHE_DIR", str(tmp_path / "cache"))
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.icosphere(subdivisions=2).export(meshes / "ball.ply")
    trimesh.creation.box().subdivide().export(meshes / "box.obj")
    (meshes / "broken.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 2\nend_header\n")
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "viewplan.cli", "batch", str(meshes), "--out", str(out), *SMALL,
           "--rccs", "1.0", "0.9", "--methods", "greedy", "alternating"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert r.returncode == 1, r.stderr  # one mesh failed, the others ran
    summary = (out / "summary.csv").read_text().splitlines()
    assert len(summary) == 1 + 3 * 2 * 2
    broken = [line for line in summary if line.startswith("broken")]
    assert len(broken) == 4 and all("broken.ply" in line and "cannot read" in line for line in broken)
    for name in ("ball.ply", "box.obj"):
        for rcc in (1.0, 0.9):
            for method in ("greedy", "alternating"):
                spec = JobSpec(mesh=str(meshes / name), cameras="sphere:16", width=64, height=48, jobs=1,
                               rcc=rcc, method=method)
                mine = pipeline.run(spec).plan
                key = f"{name.split('.')[0]}__{method}__rcc{rcc:g}__seed0"
                assert json.loads((out / "jobs" / f"{key}.json").read_text())["views"] == mine.views
    done = out / "jobs" / "ball__greedy__rcc1__seed0.json"
    stamp = done.stat().st_mtime_ns
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert "8 already done, 4 to run" in again.stdout and done.stat().st_mtime_ns == stamp


def test_an_unreachable_ray_address_fails_fast(tmp_path):
    mesh = tmp_path / "ball.ply"
    trimesh.creation.icosphere(subdivisions=1).export(mesh)
    r = subprocess.run([sys.executable, "-m", "viewplan.cli", "visibility", str(mesh), "--out", str(tmp_path / "v.npz"),
                        "--ray", "127.0.0.1:1", *SMALL], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "ray:" in r.stderr, r.stderr  # no cluster there, or no ray extra installed
    assert not (tmp_path / "v.npz").exists()


def test_serve_with_an_unreachable_ray_address_fails_fast(tmp_path):
    r = subprocess.run([sys.executable, "-m", "viewplan_server", "--address", "127.0.0.1:0", "--data-dir",
                        str(tmp_path / "data"), "--ray", "127.0.0.1:1"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "ray:" in r.stderr and "Traceback" not in r.stderr, r.stderr
