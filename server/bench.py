"""``viewplan bench-service``: health latency of a loaded server beside the same server idle.

Load: ``--streams`` open WatchJob streams on a long job plus ``--clients`` clients that each plan a
small mesh and wait for it (so they watch too). A prober checks health every 20 ms throughout.
The server runs in this process on 127.0.0.1 (its jobs in worker processes).
"""

from __future__ import annotations

import tempfile
import threading
import time
from pathlib import Path

import grpc
import numpy as np
from grpc_health.v1 import health_pb2, health_pb2_grpc

from viewplan_client.v1 import viewplan_pb2 as pb
from viewplan_client.v1 import viewplan_pb2_grpc as pb_grpc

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
                long_job = c.create_job(mesh_id, method="td", episodes=10_000_000, time_limit=600, **SMALL)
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
            for s in streams:
                s.cancel()
            with vcl.Client(address) as c:
                c.cancel(long_job)
            time.sleep(1.0)  # the streams' threads notice the cancel
        finally:
            stop(server, parts, grace=1.0)
    done = sum(s == "succeeded" for s in states)
    print(f"server on {address}: {args.workers} job workers, {opened} WatchJob streams held open, "
          f"{args.clients} clients planning")
    print(f"health, idle (reference): {_latency(idle)}")
    print(f"health, loaded:           {_latency(loaded)}")
    print(f"jobs: {done} of {args.clients} succeeded in {seconds:.1f} s")
    return 0 if done == args.clients else 1
