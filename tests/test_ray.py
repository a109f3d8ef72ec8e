"""On a real Ray cluster: a head and a second worker node on 127.0.0.1 (CPU only), started
and stopped by their process ids. Sharded rendering, batches, a killed worker, the service backend."""

import importlib.util
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

import viewplan_client as vcl
from viewplan import pipeline
from viewplan import visibility as vv
from viewplan.cli import main
from viewplan.spec import JobSpec
from viewplan_ray import local_cluster

from .serving import SMALL as SERVER_SMALL
from .serving import Server

pytestmark = [pytest.mark.ray, pytest.mark.xdist_group("ray"),
              pytest.mark.skipif(importlib.util.find_spec("ray") is None,
                                 reason="the ray extra is not installed (pip install -e '.[ray]')")]

SMALL = ["--cameras", "sphere:24", "--width", "64", "--height", "48"]


def listening() -> set[tuple[str, int]]:
    """(address, port) of every listening TCP socket on this machine, from /proc/net/tcp{,6}."""
    out = set()
    for name in ("tcp", "tcp6"):
        path = Path("/proc/net") / name
        if not path.exists():
            continue
        for line in path.read_text().splitlines()[1:]:
            local, state = line.split()[1], line.split()[3]
            if state == "0A":
                addr, port = local.split(":")
                out.add((addr, int(port, 16)))
    return out


LOOPBACK = {"0100007F", "00000000000000000000000001000000", "0000000000000000FFFF00000100007F"}


@pytest.fixture(scope="module")
def cluster():
    before = listening()
    with local_cluster(nodes=2, cpus_per_node=1) as address:
        yield address, before


def ray_workers(task: str) -> list[int]:
    """Process ids of Ray workers that run ``task`` now (Ray titles them ``ray::TASK``)."""
    pids = []
    for proc in Path("/proc").iterdir():
        if proc.name.isdigit():
            try:
                cmd = (proc / "cmdline").read_bytes()
            except OSError:
                continue
            if cmd.startswith(f"ray::{task}".encode()):
                pids.append(int(proc.name))
    return pids


def test_the_cluster_listens_on_loopback_only(cluster):
    address, before = cluster
    opened = listening() - before
    assert any(port == int(address.rsplit(":", 1)[1]) for _, port in opened)  # the head's GCS is among them
    assert all(addr in LOOPBACK for addr, _ in opened), sorted(opened)


@pytest.mark.slow
def test_sharded_visibility_equals_the_local_matrix(cluster, tmp_path, monkeypatch):
    address, _ = cluster
    mesh = tmp_path / "ball.ply"
    trimesh.creation.icosphere(subdivisions=3).export(mesh)
    outs = {}
    for where in ("local", "ray"):  # Ray's in a child: this process never joins the cluster, which outlives it
        out = tmp_path / f"{where}.npz"
        monkeypatch.setenv("VIEWPLAN_CACHE_DIR", str(tmp_path / f"cache-{where}"))  # each renders afresh
        args = ["visibility", str(mesh), "--out", str(out), *SMALL]
        if where == "local":
            assert main(args) == 0
        else:
            r = subprocess.run([sys.executable, "-m", "viewplan.cli", *args, "--ray", address], capture_output=True,
                               text=True, timeout=180)
            assert r.returncode == 0, r.stderr
        outs[where] = vv.load(out).pixels
    assert outs["ray"].shape == outs["local"].shape and (outs["ray"] != outs["local"]).nnz == 0
    assert outs["local"].nnz > 0


def test_a_batch_gives_the_one_by_one_plans_even_when_a_worker_is_killed(cluster, tmp_path, monkeypatch):
    address, _ = cluster
    monkeypatch.setenv("VIEWPLAN_CACHE_DIR", str(tmp_path / "cache"))
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    for k in range(4):
        trimesh.creation.icosphere(subdivisions=2 + k % 2, radius=1 + k).export(meshes / f"ball{k}.ply")
    (meshes / "broken.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 2\nend_header\n")
    out = tmp_path / "out"
    proc = subprocess.Popen([sys.executable, "-m", "viewplan.cli", "batch", str(meshes), "--out", str(out), *SMALL,
                             "--methods", "greedy", "alternating", "--ray", address],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    killed, deadline = [], time.monotonic() + 120
    while not killed and proc.poll() is None and time.monotonic() < deadline:
        pids = ray_workers("run_one")
        if pids:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])
        time.sleep(0.02)
    stdout, stderr = proc.communicate(timeout=300)
    assert killed, "no Ray worker ran a batch job"
    assert proc.returncode == 1, stderr  # the broken mesh failed, the others ran
    broken = [line for line in (out / "summary.csv").read_text().splitlines() if line.startswith("broken")]
    assert len(broken) == 2 and all("cannot read" in line for line in broken)
    for k in range(4):
        for method in ("greedy", "alternating"):
            spec = JobSpec(mesh=str(meshes / f"ball{k}.ply"), cameras="sphere:24", width=64, height=48, jobs=1,
                           method=method)
            plan = json.loads((out / "jobs" / f"ball{k}__{method}__rcc1__seed0.json").read_text())
            assert plan["views"] == pipeline.run(spec).plan.views


@pytest.mark.slow
def test_the_service_on_ray_runs_cancels_and_recovers_jobs(cluster, tmp_path):
    address, _ = cluster
    mesh = tmp_path / "ico.ply"
    trimesh.creation.icosphere(subdivisions=3).export(mesh, encoding="ascii")
    s = Server(tmp_path / "data", "--ray", address, "--workers", "2")
    try:
        assert "Ray tasks" in s.first_line
        with vcl.Client(s.address) as c:
            mesh_id = c.upload_mesh(mesh)
            plain = c.create_job(mesh_id, method="greedy", **SERVER_SMALL)
            long = c.create_job(mesh_id, method="td", episodes=10_000_000, time_limit=300, **SERVER_SMALL)
            assert c.wait(plain, timeout=120)["state"] == "succeeded"
            spec = JobSpec(mesh=str(mesh), method="greedy", jobs=1, **SERVER_SMALL)
            assert c.result(plain)["views"] == pipeline.run(spec).plan.views
            deadline = time.monotonic() + 60
            while c.status(long)["progress"].get("episode", 0) < 5 and time.monotonic() < deadline:
                time.sleep(0.1)
            assert c.status(long)["progress"]["stage"] == "planning"  # progress comes back from the task
            c.cancel(long)
            assert c.wait(long, timeout=60)["state"] == "cancelled"

            lost = c.create_job(mesh_id, method="sarsa", episodes=300, **SERVER_SMALL)
            deadline = time.monotonic() + 60
            while not ray_workers("run_job") and time.monotonic() < deadline:
                time.sleep(0.02)
            for pid in ray_workers("run_job"):
                os.kill(pid, signal.SIGKILL)  # the worker is lost mid-job
            done = c.wait(lost, timeout=180)
            assert done["state"] == "succeeded" and done["attempts"] == 2, done
            assert np.isfinite(c.result(lost)["coverage"])
    finally:
        s.stop()


@pytest.mark.slow
def test_a_report_on_ray_equals_the_local_report(cluster, tmp_path):
    address, _ = cluster
    meshes = tmp_path / "meshes"
    meshes.mkdir()
    trimesh.creation.box().subdivide().export(meshes / "box.ply")
    trimesh.creation.icosphere(subdivisions=2).export(meshes / "ball.obj")
    common = ["--cameras", "sphere:16", "--width", "64", "--height", "48", "--episodes", "15", "--methods", "greedy",
              "td", "exact", "--fig8-rccs", "0.9", "--fig8-episodes", "5", "--time-limit", "5"]
    assert main(["report", str(meshes), "--out", str(tmp_path / "local"), *common]) == 0
    r = subprocess.run([sys.executable, "-m", "viewplan.cli", "report", str(meshes), "--out", str(tmp_path / "ray"),
                        *common, "--ray", address], capture_output=True, text=True, timeout=300)  # a child, as above
    assert r.returncode == 0, r.stderr
    local, ray = (json.loads((tmp_path / w / "results.json").read_text()) for w in ("local", "ray"))
    assert [r["name"] for r in ray] == [r["name"] for r in local] and len(local) == 2
    assert [(r["views"], r["by_rcc"], r["lower_bound"]) for r in ray] == \
        [(r["views"], r["by_rcc"], r["lower_bound"]) for r in local]
    pictures = sorted(f.name for f in (tmp_path / "local" / "meshes").iterdir())
    assert pictures == sorted(f.name for f in (tmp_path / "ray" / "meshes").iterdir()) and "box_fig6.png" in pictures
