"""Against a real server on a loopback port: streams cannot starve health, lists page and
delete, text meshes in any 8-bit encoding, jobs end, tiny RCCs, graceful restarts, clean errors."""

import signal
import time

import grpc
import numpy as np
import pytest
import trimesh

import viewplan_client as vcl
from viewplan_proto.v1 import viewplan_pb2 as pb
from viewplan_proto.v1 import viewplan_pb2_grpc as pb_grpc

from .serving import SMALL, InProcess, Server, raw_upload


def health_ms(address, n=20) -> list[float]:
    from grpc_health.v1 import health_pb2, health_pb2_grpc

    stub = health_pb2_grpc.HealthStub(grpc.insecure_channel(address))
    out = []
    for _ in range(n):
        t = time.perf_counter()
        assert stub.Check(health_pb2.HealthCheckRequest(), timeout=5).status == health_pb2.HealthCheckResponse.SERVING
        out.append(1000 * (time.perf_counter() - t))
    return out


def test_open_watch_streams_cannot_starve_health_or_unary_calls(tmp_path, mesh_file):
    s = InProcess(tmp_path / "data", workers=1, max_watchers=6)
    try:
        with vcl.Client(s.address) as c:
            job = c.create_job(c.upload_mesh(mesh_file), method="td", episodes=10_000_000, time_limit=60, **SMALL)
            stub = pb_grpc.ViewPlannerStub(grpc.insecure_channel(s.address))
            streams = [stub.WatchJob(pb.WatchJobRequest(job_id=job)) for _ in range(6)]
            for st in streams:
                next(st)  # each holds its slot now
            with pytest.raises(grpc.RpcError) as err:
                next(stub.WatchJob(pb.WatchJobRequest(job_id=job)))
            assert err.value.code() == grpc.StatusCode.RESOURCE_EXHAUSTED
            assert max(health_ms(s.address)) < 500
            assert c.status(job)["job_id"] == job  # unary calls still answer
            for st in streams:
                st.cancel()
            c.cancel(job)
    finally:
        s.stop()


@pytest.mark.slow
def test_list_pages_summaries_and_deletes(tmp_path, mesh_file):
    s = InProcess(tmp_path / "data", workers=1)
    try:
        with vcl.Client(s.address) as c:
            mesh_id = c.upload_mesh(mesh_file)
            cams = [{"position": [3.0 * np.cos(a), 3.0 * np.sin(a), 0.5], "look_at": [0, 0, 0]}
                    for a in np.linspace(0, 2 * np.pi, 40, endpoint=False)]
            jobs = [c.create_job(mesh_id, cameras=cams, width=64, height=48) for _ in range(5)]
            for j in jobs:
                assert c.wait(j)["state"] == "succeeded"
            stub = pb_grpc.ViewPlannerStub(grpc.insecure_channel(s.address))
            first = stub.ListJobs(pb.ListJobsRequest(page_size=2))
            assert len(first.jobs) == 2 and first.next_page_token
            assert first.jobs[0].n_cameras == 40 and not first.jobs[0].spec.cameras.list.cameras  # summary
            assert stub.GetJob(pb.GetJobRequest(job_id=jobs[0])).spec.cameras.list.cameras  # the full job
            listed = c.list_jobs(page_size=2)
            assert [j["job_id"] for j in listed] == jobs
            with pytest.raises(grpc.RpcError) as err:
                stub.ListJobs(pb.ListJobsRequest(page_token="zz"))
            assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "page_token" in err.value.details()
            c.delete_job(jobs[0])
            assert [j["job_id"] for j in c.list_jobs()] == jobs[1:]
            with pytest.raises(vcl.ClientError) as err:
                c.status(jobs[0])
            assert err.value.code == "NOT_FOUND"
            busy = c.create_job(mesh_id, method="td", episodes=10_000_000, time_limit=60, **SMALL)
            with pytest.raises(vcl.ClientError) as err:
                c.delete_mesh(mesh_id)
            assert err.value.code == "FAILED_PRECONDITION"
            with pytest.raises(vcl.ClientError) as err:
                c.delete_job(busy)
            assert err.value.code == "FAILED_PRECONDITION"
            c.cancel(busy)
            while c.status(busy)["state"] not in ("cancelled", "failed"):
                time.sleep(0.1)
            assert [m["mesh_id"] for m in c.list_meshes()] == [mesh_id]
            c.delete_mesh(mesh_id)
            assert c.list_meshes() == []
            with pytest.raises(vcl.ClientError) as err:
                c.create_job(mesh_id)
            assert err.value.code == "NOT_FOUND"
    finally:
        s.stop()


def test_text_meshes_in_latin1_load_and_garbage_names_the_clients_file(tmp_path):
    s = InProcess(tmp_path / "data", workers=1)
    try:
        obj = trimesh.exchange.obj.export_obj(trimesh.creation.box()).encode()
        with vcl.Client(s.address) as c:
            latin = tmp_path / "caf\u00e9.obj"
            latin.write_bytes(b"# mod\xe8le en Latin-1\n" + obj)
            assert c.upload_mesh(latin)
        rng = np.random.default_rng(0)
        for suffix in (".obj", ".stl", ".off", ".ply"):
            with pytest.raises(grpc.RpcError) as err:
                raw_upload(s.address, rng.bytes(600), f"part{suffix}")
            msg = err.value.details()
            assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and f"part{suffix}" in msg, msg
            assert "/" not in msg and "charset" not in msg and "Error(" not in msg, msg
        assert not any((tmp_path / "data" / "uploads").iterdir())
    finally:
        s.stop()


def test_agents_stop_at_the_time_limit_and_the_server_caps_it(tmp_path, mesh_file):
    s = InProcess(tmp_path / "data", workers=1, max_job_seconds=30)
    try:
        with vcl.Client(s.address) as c:
            mesh_id = c.upload_mesh(mesh_file)
            t = time.time()
            job = c.create_job(mesh_id, method="td", episodes=10_000_000, time_limit=2.0, **SMALL)
            final = c.wait(job, timeout=120)
            assert final["state"] == "succeeded" and time.time() - t < 60
            res = c.result(job)
            assert 0 < res["episodes"] < 10_000_000 and any("time limit" in n for n in res["trace"])
            assert final["progress"]["best_views"] == res["n_views"] > 0  # the last event has the final figures
            assert final["progress"]["episode"] == res["episodes"]
            with pytest.raises(vcl.ClientError) as err:
                c.create_job(mesh_id, time_limit=31)
            assert err.value.code == "INVALID_ARGUMENT" and "spec.time_limit" in err.value.details
            tiny = c.create_job(mesh_id, rcc=1e-9, **SMALL)
            assert c.wait(tiny)["state"] == "succeeded"
            res = c.result(tiny)
            assert res["n_views"] >= 1 and res["coverage"] > 0
    finally:
        s.stop()


def test_graceful_restarts_never_fail_a_job_and_stale_uploads_go(tmp_path, mesh_file):
    data = tmp_path / "data"
    s = Server(data)
    try:
        with vcl.Client(s.address) as c:
            job = c.create_job(c.upload_mesh(mesh_file), method="td", episodes=10_000_000, time_limit=600, **SMALL)
    finally:
        pass
    for _ in range(4):  # more than the 3 attempts a crash may cost
        with vcl.Client(s.address) as c:
            deadline = time.time() + 60
            while c.status(job)["progress"].get("stage") != "planning" and time.time() < deadline:
                time.sleep(0.1)
            assert c.status(job)["state"] == "running"  # and training: the worker runs, not just claimed
        s.stop(signal.SIGTERM)
        (data / "uploads" / "123-456.obj").write_bytes(b"half an upload")  # as a kill -9 mid-upload leaves
        s = Server(data)
        assert not any((data / "uploads").iterdir())
    try:
        with vcl.Client(s.address) as c:
            st = c.status(job)
            assert st["state"] in ("queued", "running") and st["attempts"] <= 1
            c.cancel(job)
    finally:
        s.stop()


def test_bearer_scheme_is_case_insensitive(tmp_path):
    s = InProcess(tmp_path / "data", workers=1, token="s3cret")
    try:
        stub = pb_grpc.ViewPlannerStub(grpc.insecure_channel(s.address))
        for header in ("bearer s3cret", "BEARER s3cret", "Bearer s3cret"):
            stub.ListJobs(pb.ListJobsRequest(), metadata=[("authorization", header)])
        for header in ("bearer wrong", "s3cret", "Basic s3cret"):
            with pytest.raises(grpc.RpcError) as err:
                stub.ListJobs(pb.ListJobsRequest(), metadata=[("authorization", header)])
            assert err.value.code() == grpc.StatusCode.UNAUTHENTICATED
    finally:
        s.stop()


@pytest.mark.slow
def test_a_restarted_training_goes_on_from_its_checkpoint(tmp_path, mesh_file):
    data = tmp_path / "data"
    s = Server(data)
    with vcl.Client(s.address) as c:
        job = c.create_job(c.upload_mesh(mesh_file), method="td", episodes=10_000_000, time_limit=600, **SMALL)
        deadline = time.time() + 90
        while time.time() < deadline and not (data / "results" / f"{job}.ckpt.npz").exists():
            time.sleep(0.2)
        time.sleep(0.5)
        before = c.status(job)["progress"]["episode"]
    assert before > 0 and (data / "results" / f"{job}.ckpt.npz").exists()
    s.stop(signal.SIGKILL)  # a crash: only the checkpoint survives
    s = Server(data)
    try:
        with vcl.Client(s.address) as c:
            deadline = time.time() + 90
            first = None
            for event in c.watch(job, timeout=90):
                if event["progress"].get("stage") == "planning" and event["progress"]["episode"] > 0:
                    first = event["progress"]["episode"]
                    break
            assert first is not None and first >= before * 0.5 and first > 10, (before, first)
            c.cancel(job)
            while c.status(job)["state"] not in ("cancelled", "failed") and time.time() < deadline:
                time.sleep(0.1)
        assert not (data / "results" / f"{job}.ckpt.npz").exists()
    finally:
        s.stop()
