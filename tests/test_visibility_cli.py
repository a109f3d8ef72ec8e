"""Visibility matrices on disk and the command line, end to end with real rendering."""

import json
import mmap
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from viewplan import bench_scale, shapes
from viewplan import cameras as vc
from viewplan import mesh as vm
from viewplan import visibility as vv
from viewplan.cli import main
from viewplan.errors import InvalidInputError


def run_cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "viewplan.cli", *map(str, args)], capture_output=True, text=True,
                          cwd=cwd, timeout=300)


@pytest.fixture
def box_file(tmp_path):
    path = tmp_path / "box.ply"
    trimesh.creation.box().subdivide().export(path)
    return path


def test_npz_round_trip_is_readable_with_numpy_alone(tmp_path):
    m = vm.builtin("two-boxes")
    vis = vv.compute(m, vc.generate("sphere:6", m, 64, 48))
    path = tmp_path / "v.npz"
    vv.save(vis, path)
    z = np.load(path)
    assert z["vis_indptr"].shape == (7,) and z["faces"].shape == (m.n_faces, 3)
    back = vv.load(path)
    assert np.array_equal(back.pixels.toarray(), vis.pixels.toarray())
    assert back.cameras.hash == vis.cameras.hash and back.mesh.hash == m.hash


def test_large_members_are_memory_mapped_and_version_1_files_load(tmp_path, monkeypatch):
    m = vm.builtin("two-boxes")
    vis = vv.compute(m, vc.generate("sphere:6", m, 64, 48))
    path = tmp_path / "v.npz"
    vv.save(vis, path)
    assert np.load(path)["vis_indices"].dtype == np.int32
    monkeypatch.setattr(vv, "MMAP_BYTES", 1)
    back = vv.load(path)
    base = back.pixels.indices
    while base is not None and not isinstance(base, mmap.mmap):
        base = getattr(base, "base", None)
    assert base is not None  # a view of the file, not a copy
    assert (back.pixels != vis.pixels).nnz == 0
    with np.load(path) as z:  # version 1: int64 ids, compressed, rows in any order
        old = {k: z[k] for k in z.files}
    old["format_version"], old["vis_indices"] = np.int64(1), old["vis_indices"].astype(np.int64)
    a, b = old["vis_indptr"][:2]
    old["vis_indices"][a:b], old["vis_pixels"][a:b] = old["vis_indices"][a:b][::-1], old["vis_pixels"][a:b][::-1]
    np.savez_compressed(tmp_path / "v1.npz", **old)
    back = vv.load(tmp_path / "v1.npz")
    assert back.pixels.has_canonical_format and (back.pixels != vis.pixels).nnz == 0


def test_culling_large_closed_meshes_keeps_the_matrix(monkeypatch):
    m = shapes.rough_sphere(12_000, seed=1)
    cams = vc.generate("sphere:48", m, 160, 120)
    both = vv.compute(m, cams)
    monkeypatch.setattr(vv, "CULL_MIN_FACES", 0)
    culled = vv.compute(m, cams)
    a, b = both.pixels.astype(bool), culled.pixels.astype(bool)
    assert (a != b).nnz <= 1e-3 * a.nnz  # depth ties on silhouettes at most
    assert a.nnz > 48 * 2000


def test_the_scale_bench_measures_a_process_tree_s_peak_memory():
    grow = "import numpy as np, time; a = np.ones(300 * 2**20 // 8); time.sleep(0.3); print(a.size)"
    seconds, peak, out = bench_scale.measure([sys.executable, "-c", grow], {})
    assert out.strip() == str(300 * 2**20 // 8) and peak >= 300 * 2**20 and seconds >= 0.3
    with pytest.raises(RuntimeError, match="failed"):
        bench_scale.measure([sys.executable, "-c", "raise SystemExit(3)"], {})


def test_thresholds_and_limits(tmp_path):
    m = vm.builtin("sphere")
    cams = vc.generate("sphere:4", m, 64, 48)
    full = vv.compute(m, cams)
    strict = vv.compute(m, cams, vv.Settings(min_pixels=5, mode="pixels"))
    assert strict.pixels.nnz < full.pixels.nnz and strict.pixels.data.min() >= 5
    grazing = vv.compute(m, cams, vv.Settings(max_incidence_deg=30))
    assert grazing.pixels.nnz < full.pixels.nnz
    near = vv.compute(m, cams, vv.Settings(max_range=1.0))
    assert near.pixels.nnz == 0  # the cameras stand further than 1 from every face
    with pytest.raises(InvalidInputError, match="min_pixels"):
        vv.Settings(min_pixels=0)


def test_cache_serves_the_same_matrix(tmp_path):
    m = vm.builtin("box")
    cams = vc.generate("sphere:4", m, 32, 24)
    a = vv.cached(m, cams, cache_dir=tmp_path)
    files = list((tmp_path / "visibility").glob("*.npz"))
    assert len(files) == 1
    b = vv.cached(m, cams, cache_dir=tmp_path)
    assert np.array_equal(a.pixels.toarray(), b.pixels.toarray())
    files[0].write_bytes(b"damaged")  # a damaged entry is recomputed
    assert np.array_equal(vv.cached(m, cams, cache_dir=tmp_path).pixels.toarray(), a.pixels.toarray())


def test_cli_visibility_then_plan_json(tmp_path, box_file, capsys, monkeypatch):
    monkeypatch.setenv("VIEWPLAN_CACHE_DIR", str(tmp_path / "cache"))
    out = tmp_path / "vis.npz"
    r = run_cli("visibility", box_file, "--cameras", "sphere:20", "--width", "64", "--height", "48", "--out", out)
    assert r.returncode == 0, r.stderr
    assert "0 degenerate" in r.stdout and "0 border" in r.stdout
    (entry,) = (tmp_path / "cache" / "visibility").glob("*.npz")
    assert entry.read_bytes() == out.read_bytes()  # the cache entry, byte for byte
    for method in ("greedy", "alternating", "exact", "td"):  # in this process: the command's own process is above
        extra = ["--episodes", "20"] if method == "td" else []
        assert main(["plan", str(out), "--method", method, "--json", *extra]) == 0
        doc = json.loads(capsys.readouterr().out)
        for key in ("method", "views", "coverage", "rcc", "n_views", "n_candidates", "seconds"):
            assert key in doc
        assert doc["coverage"] >= 1.0 - 1e-9 and doc["n_views"] == len(doc["views"])
        if method == "td":
            assert doc["episodes"] == 20 and doc["ms_per_episode"] > 0 and doc["source"] in (
                "policy", "best-episode", "greedy")
        if method == "exact":
            assert doc["optimal"] is True and doc["lower_bound"] == doc["n_views"]


def test_cli_plan_from_a_mesh_uses_the_cache(tmp_path, box_file, monkeypatch):
    monkeypatch.setenv("VIEWPLAN_CACHE_DIR", str(tmp_path / "cache"))
    args = ["plan", box_file, "--cameras", "sphere:10", "--width", "48", "--height", "36", "--json"]
    assert run_cli(*args).returncode == 0
    assert len(list((tmp_path / "cache" / "visibility").glob("*.npz"))) == 1


@pytest.mark.parametrize("args, needle", [
    (["plan", "{box}", "--rcc", "1.5"], "rcc"),
    (["plan", "{box}", "--method", "nope"], "method"),
    (["plan", "{nan}"], "not finite"),
    (["plan", "{box}", "--cameras", "{empty}"], "empty"),
])
def test_cli_bad_input_is_a_clear_error(tmp_path, box_file, args, needle, capsys):
    nan = tmp_path / "nan.obj"
    nan.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    empty = tmp_path / "empty.json"
    empty.write_text('{"cameras": []}')
    filled = [a.format(box=box_file, nan=nan, empty=empty) for a in args]
    assert main(filled + ["--width", "32", "--height", "24"]) == 2
    assert needle in capsys.readouterr().err


def test_top_level_plan_api(tmp_path, box_file, monkeypatch):
    import viewplan

    monkeypatch.setenv("VIEWPLAN_CACHE_DIR", str(tmp_path / "cache"))
    p = viewplan.plan(box_file, "exact", cameras="sphere:12", width=48, height=36)
    assert p.optimal and p.coverage >= 1 - 1e-9 and len(p.mesh_hash) == 64
    q = viewplan.plan(vm.load(box_file), "greedy", cameras="sphere:12", width=48, height=36)
    assert q.n_views >= p.n_views and q.camera_hash == p.camera_hash


def test_demo_runs_end_to_end(tmp_path, monkeypatch):
    monkeypatch.setenv("VIEWPLAN_CACHE_DIR", str(tmp_path / "cache"))
    assert main(["demo", "--out", str(tmp_path / "demo"), "--episodes", "50"]) == 0
    plans = {p["method"]: p for p in json.loads((tmp_path / "demo" / "plans.json").read_text())}
    assert plans["td"]["n_views"] <= plans["greedy"]["n_views"]
    assert plans["exact"]["lower_bound"] <= plans["exact"]["n_views"] <= plans["td"]["n_views"]
    assert (tmp_path / "demo" / "coverage.png").stat().st_size > 1000
    assert "viewplan-data" in (tmp_path / "demo" / "viewer.html").read_text()
