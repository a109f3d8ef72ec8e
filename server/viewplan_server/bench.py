"""``viewplan bench-service``: health latency of a loaded server beside the same server idle, and
the server's peak memory while clients create jobs on a large mesh.

Load: ``--streams`` open WatchJob streams on a long job with an explicit list of ``--cameras``
cameras (the amplification case: every reply about it could carry megabytes) plus ``--clients``
clients that each plan a small mesh and wait for it (so they watch too). A prober checks health
every 20 ms throughout. The server runs in this process on 127.0.0.1 (its jobs in worker processes).

Memory (``--memory-faces F``): a server in a process of its own; one client uploads a generated
mesh of about F faces, then 4 clients create jobs on it at once; its peak resident memory (VmHWM)
is printed beside its memory before the upload.
"""

from __future__ import annotations

import tempfile
import threading
import time
from pathlib import Path

import grpc
import numpy as np
from grpc_health.v1 import health_pb2, health_pb2_grpc

from viewplan_proto.v1 import viewplan_pb2 as pb
from viewplan_proto.v1 import viewplan_pb2_grpc as pb_grpc

SMALL = {"cameras": "sphere:20", "width": 96, "height": 72}


def _probe(address: str, stop: threading.Event, out: list) -> None:
    stub = health_pb2_grpc.HealthStub(grpc.insecure_channel(address))
    while not stop.is_set():
        t = time.perf_counter()
        try:
            stub.Check(health_pb2.HealthCheckRequest(), timeout=5)
            out.append(1000 * (time.perf_counter() - t))
        except grpc.RpcError:
            out.append(float("inf"))
        time.sleep(0.02)


def _latency(samples: list) -> str:
    a = np.asarray(samples)
    return (f"p50 {np.percentile(a, 50):6.1f} ms, p99 {np.percentile(a, 99):6.1f} ms, max {a.max():6.1f} ms "
            f"({len(a)} checks)")


def run(args) -> int:
    import trimesh

    import viewplan_client as vcl

    from .config import ServerConfig
    from .main import create_server, start, stop

    with tempfile.TemporaryDirectory() as tmp:
        mesh = Path(tmp) / "ico.ply"
        trimesh.creation.icosphere(subdivisions=3).export(mesh)
        config = ServerConfig(data_dir=str(Path(tmp) / "data"), workers=args.workers,
                              max_watchers=args.streams + args.clients + 8)
        server, port, parts = create_server("127.0.0.1:0", config)
        start(server, parts)
        address = f"127.0.0.1:{port}"
        try:
            idle: list = []
            stop_probe = threading.Event()
            prober = threading.Thread(target=_probe, args=(address, stop_probe, idle))
            prober.start()
            time.sleep(2.0)
            stop_probe.set()
            prober.join()
            with vcl.Client(address) as c:
                mesh_id = c.upload_mesh(mesh)
                a = np.linspace(0.0, 2.0 * np.pi, max(args.cameras, 1), endpoint=False)
                cams = [{"position": [3.0 * np.cos(t), 3.0 * np.sin(t), 0.5], "look_at": [0.0, 0.0, 0.0]} for t in a]
                t = time.perf_counter()
                long_job = c.create_job(mesh_id, method="td", episodes=10_000_000, time_limit=600, width=32, height=24,
                                        cameras=cams if args.cameras else "sphere:20")
                create_s = time.perf_counter() - t
                t = time.perf_counter()
                c.status(long_job)
                get_s = time.perf_counter() - t
            stub = pb_grpc.ViewPlannerStub(grpc.insecure_channel(address))
            streams = [stub.WatchJob(pb.WatchJobRequest(job_id=long_job)) for _ in range(args.streams)]
            opened = sum(1 for s in streams if next(s, None) is not None)
            loaded: list = []
            stop_probe = threading.Event()
            prober = threading.Thread(target=_probe, args=(address, stop_probe, loaded))
            prober.start()
            states: list = []

            def client(k: int) -> None:
                with vcl.Client(address) as c:
                    job = c.create_job(c.upload_mesh(mesh), method="greedy", rcc=1.0 - 0.001 * k, **SMALL)
                    states.append(c.wait(job, timeout=600)["state"])

            t = time.perf_counter()
            threads = [threading.Thread(target=client, args=(k,)) for k in range(args.clients)]
            for th in threads:
                th.start()
            for th in threads:
                th.join()
            seconds = time.perf_counter() - t
            stop_probe.set()
            prober.join()
            with vcl.Client(address) as c:
                t = time.perf_counter()
                c.status(long_job)
                get_loaded_s = time.perf_counter() - t
                t = time.perf_counter()
                c.list_jobs()
                list_loaded_s = time.perf_counter() - t
            for s in streams:
                s.cancel()
            with vcl.Client(address) as c:
                c.cancel(long_job)
            time.sleep(1.0)  # the streams' threads notice the cancel
        finally:
            stop(server, parts, grace=1.0)
    done = sum(s == "succeeded" for s in states)
    print(f"server on {address}: {args.workers} job workers, {opened} WatchJob streams held open on a job of "
          f"{args.cameras} listed cameras, {args.clients} clients planning")
    print(f"that job: CreateJob {create_s:.2f} s, GetJob {1000 * get_s:.1f} ms idle, {1000 * get_loaded_s:.1f} ms "
          f"loaded; ListJobs loaded {1000 * list_loaded_s:.1f} ms")
    print(f"health, idle (reference): {_latency(idle)}")
    print(f"health, loaded:           {_latency(loaded)}")
    print(f"jobs: {done} of {args.clients} succeeded in {seconds:.1f} s")
    ok = done == args.clients
    if args.memory_faces:
        ok = memory(args.memory_faces) and ok
    return 0 if ok else 1


def _grid(faces: int):
    """A rough square terrain of about ``faces`` faces (two per grid cell), as a trimesh."""
    import trimesh

    n = max(2, int(np.sqrt(faces / 2)) + 1)
    x, y = np.meshgrid(np.linspace(0, 1, n), np.linspace(0, 1, n))
    z = 0.05 * np.sin(17 * x) * np.cos(13 * y)
    i = np.arange(n * n).reshape(n, n)[:-1, :-1].ravel()
    quads = np.stack([i, i + 1, i + n + 1, i + n], axis=1)
    tris = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    return trimesh.Trimesh(np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1), tris, process=False)


def _vm_kb(pid: int, key: str) -> int:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith(key))


def memory(faces: int) -> bool:
    """The memory case; True when every CreateJob was accepted."""
    import re
    import subprocess
    import sys

    import viewplan_client as vcl

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "grid.ply"
        mesh = _grid(faces)
        mesh.export(path)
        del mesh
        proc = subprocess.Popen([sys.executable, "-m", "viewplan_server", "--address", "127.0.0.1:0", "--data-dir",
                                 str(Path(tmp) / "data"), "--max-mesh-mb", "1024"], stdout=subprocess.PIPE,
                                text=True)
        try:
            address = re.search(r"listening on (\S+) ", proc.stdout.readline()).group(1)
            before = _vm_kb(proc.pid, "VmRSS")
            t = time.perf_counter()
            with vcl.Client(address, timeout=600) as c:
                mesh_id = c.upload_mesh(path)
            upload_s = time.perf_counter() - t
            ids: list = []

            def create() -> None:
                with vcl.Client(address) as c:
                    ids.append(c.create_job(mesh_id, cameras="sphere:2000", width=640, height=480))

            t = time.perf_counter()
            threads = [threading.Thread(target=create) for _ in range(4)]
            for th in threads:
                th.start()
            for th in threads:
                th.join()
            create_s = time.perf_counter() - t
            peak = _vm_kb(proc.pid, "VmHWM")
            with vcl.Client(address) as c:
                for job in ids:
                    c.cancel(job)
        finally:
            proc.terminate()
            proc.wait(timeout=60)
        size_mb = path.stat().st_size / 2**20
    print(f"memory: a {faces}-face mesh ({size_mb:.0f} MB binary PLY) uploaded in {upload_s:.1f} s, 4 CreateJobs "
          f"in {create_s:.2f} s; server resident {before / 1024:.0f} MB before, peak {peak / 1024:.0f} MB")
    return len(ids) == 4
