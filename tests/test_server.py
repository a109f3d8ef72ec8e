"""A real gRPC server on a loopback port, real worker processes, a real SQLite file."""

import hashlib
import itertools
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

import viewplan_client as vcl
from viewplan import cameras as vc
from viewplan import mesh as vm
from viewplan import methods
from viewplan import visibility as vv
from viewplan.coverage import Instance
from viewplan_proto.v1 import viewplan_pb2 as pb
from viewplan_proto.v1 import viewplan_pb2_grpc as pb_grpc

from .serving import SMALL, InProcess, Server, raw_upload


@pytest.fixture
def server(tmp_path):
    s = InProcess(tmp_path / "data", workers=2)
    yield s
    s.stop()


def test_upload_in_chunks_job_to_completion_matches_the_library(server, mesh_file):
    with vcl.Client(server.address) as c:
        assert c.health() == "SERVING"
        mesh_id = c.upload_mesh(mesh_file, chunk_size=16 * 1024)  # many chunks
        assert mesh_id == hashlib.sha256(mesh_file.read_bytes()).hexdigest()
        assert c.upload_mesh(mesh_file) == mesh_id  # same content, same id
        job = c.create_job(mesh_id, method="alternating", **SMALL)
        assert c.wait(job)["state"] == "succeeded"
        res = c.result(job, include_visibility=True)
    mesh = vm.load(mesh_file)
    vis = vv.compute(mesh, vc.generate("sphere:20", mesh, 96, 72))
    local = methods.plan(Instance(mesh, vis.seen()), "alternating", 1.0)
    assert res["views"] == local.views and res["lambdas"] == local.lambdas
    assert res["coverage"] == pytest.approx(local.coverage)
    assert np.array_equal(res["visibility"]["vis_indices"], vis.pixels.indices)
    assert res["view_face_counts"] == vis.faces_per_view()[local.views].tolist()


def test_the_service_takes_every_visibility_setting(server, mesh_file):
    settings = dict(visibility="pixels", max_range=6.0, max_incidence_deg=75.0, min_resolution=5.0, min_pixels=2)
    with vcl.Client(server.address) as c:
        job = c.create_job(c.upload_mesh(mesh_file), method="greedy", **SMALL, **settings)
        assert c.wait(job)["state"] == "succeeded"
        res = c.result(job, include_visibility=True)
    mesh = vm.load(mesh_file)
    vis = vv.compute(mesh, vc.generate("sphere:20", mesh, 96, 72),
                     vv.Settings(2, 6.0, 75.0, "pixels", 5.0))
    assert res["visibility"]["visibility"] == "pixels" and float(res["visibility"]["min_resolution"]) == 5.0
    assert np.array_equal(res["visibility"]["vis_indices"], vis.pixels.indices)
    assert res["views"] == methods.plan(Instance(mesh, vis.seen()), "greedy", 1.0).views


@pytest.mark.slow
def test_eight_concurrent_clients(server, mesh_file):
    results, errors = {}, []

    def client(k):
        try:
            with vcl.Client(server.address) as c:
                mesh_id = c.upload_mesh(mesh_file)
                job = c.create_job(mesh_id, method="greedy" if k % 2 else "textbook-greedy", **SMALL)
                results[k] = (c.wait(job)["state"], c.result(job)["n_views"])
        except Exception as exc:  # noqa: BLE001
            errors.append(exc)

    threads = [threading.Thread(target=client, args=(k,)) for k in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=240)
    assert not errors and len(results) == 8
    assert all(state == "succeeded" and n > 0 for state, n in results.values())


def test_cancel_stops_a_long_training_job(server, mesh_file):
    with vcl.Client(server.address) as c:
        job = c.create_job(c.upload_mesh(mesh_file), method="td", episodes=10_000_000, **SMALL)
        deadline = time.time() + 120
        while c.status(job)["progress"].get("stage") != "planning" and time.time() < deadline:
            time.sleep(0.2)
        watched = list(itertools.islice(c.watch(job), 3))
        assert any(e["progress"]["episode"] > 0 for e in watched)  # progress events carry the episode
        t = time.time()
        c.cancel(job)
        while c.status(job)["state"] not in ("cancelled", "failed") and time.time() - t < 10:
            time.sleep(0.1)
        assert c.status(job)["state"] == "cancelled" and time.time() - t < 3
        with pytest.raises(vcl.FailedPrecondition):
            c.result(job)


def test_bad_input_gets_invalid_argument_and_the_server_stays_healthy(server, mesh_file, tmp_path):
    import grpc

    nan = tmp_path / "nan.obj"
    nan.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    with vcl.Client(server.address) as c:
        with pytest.raises(vcl.InvalidArgument, match="not finite"):
            c.upload_mesh(nan)
        mesh_id = c.upload_mesh(mesh_file)
        with pytest.raises(vcl.InvalidArgument, match="empty"):
            c.create_job(mesh_id, cameras=[])
        with pytest.raises(vcl.InvalidArgument, match="empty"):
            c.create_job(mesh_id, cameras=[], method="greedy")
        with pytest.raises(vcl.InvalidArgument, match="rcc"):
            c.create_job(mesh_id, rcc=1.5, **SMALL)
        with pytest.raises(vcl.InvalidArgument, match="method"):
            c.create_job(mesh_id, method="nope", **SMALL)
        for bad, path in [({"visibility": "bogus"}, "spec.visibility"),
                          ({"min_resolution": 0.0}, "spec.min_resolution"),
                          ({"min_resolution": float("nan")}, "spec.min_resolution"),
                          ({"height": 0}, "spec.intrinsics.height"),
                          ({"max_incidence_deg": 91}, "spec.max_incidence_deg")]:
            with pytest.raises(vcl.InvalidArgument, match=re.escape(path + ":")):
                c.create_job(mesh_id, **{**SMALL, **bad})
        with pytest.raises(vcl.NotFound):
            c.create_job("0" * 64, **SMALL)
        with pytest.raises(vcl.NotFound):
            c.status("missing")
        data = mesh_file.read_bytes()
        with pytest.raises(grpc.RpcError) as err:
            raw_upload(server.address, data, "x.ply", sha=hashlib.sha256(b"other").hexdigest())
        assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "sha256" in err.value.details()
        with pytest.raises(grpc.RpcError) as err:
            raw_upload(server.address, data[:100], "x.ply", size=len(data))
        assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and "truncated" in err.value.details()
        assert c.health() == "SERVING"
        assert c.upload_mesh(mesh_file) == mesh_id  # the stored mesh is untouched
        assert c.wait(c.create_job(mesh_id, **SMALL))["state"] == "succeeded"


@pytest.mark.slow
def descendants(pid: int) -> set[int]:
    """Every live process below ``pid``, from /proc's children lists."""
    out, todo = set(), [pid]
    while todo:
        for task in Path(f"/proc/{todo.pop()}/task").glob("*"):
            kids = [int(k) for k in (task / "children").read_text().split()]
            out.update(kids)
            todo.extend(kids)
    return out


def alive(pid: int) -> bool:
    """Running, not a zombie."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_kill_9_then_restart_loses_nothing(tmp_path, mesh_file):
    data = tmp_path / "data"
    s = Server(data, "--workers", "1")
    with vcl.Client(s.address) as c:
        mesh_id = c.upload_mesh(mesh_file)
        done = c.create_job(mesh_id, **SMALL)
        assert c.wait(done)["state"] == "succeeded"
        before = c.result(done)
        running = c.create_job(mesh_id, method="sarsa", episodes=300, **SMALL)
        deadline = time.time() + 120
        while c.status(running)["progress"].get("stage") != "planning" and time.time() < deadline:
            time.sleep(0.1)
    left = descendants(s.proc.pid)
    assert left  # the job's process, and the fork server it came from
    s.stop(signal.SIGKILL)
    deadline = time.time() + 5
    while left and time.time() < deadline:  # nothing of the killed server goes on writing
        left = {pid for pid in left if alive(pid)}
        time.sleep(0.1)
    assert not left
    s = Server(data, "--workers", "1")
    try:
        assert "re-queued 1" in s.first_line
        with vcl.Client(s.address) as c:
            assert c.result(done) == before
            job = c.wait(running, timeout=300)
            assert job["state"] == "succeeded" and job["attempts"] == 2
            assert c.result(running)["n_views"] > 0
    finally:
        s.stop()


def test_token_auth(tmp_path, mesh_file):
    s = Server(tmp_path / "data", "--token", "s3cret")
    try:
        with vcl.Client(s.address) as c:
            assert c.health() == "SERVING"  # probes need no token
            with pytest.raises(vcl.Unauthenticated):
                c.list_jobs()
            with pytest.raises(vcl.Unauthenticated):
                c.upload_mesh(mesh_file)
        with vcl.Client(s.address, token="wrong") as c, pytest.raises(vcl.Unauthenticated):
            c.list_jobs()
        with vcl.Client(s.address, token="s3cret") as c:
            assert c.list_jobs() == []
    finally:
        s.stop()


def test_sigterm_drains_and_requeues(tmp_path, mesh_file):
    data = tmp_path / "data"
    s = Server(data)
    with vcl.Client(s.address) as c:
        job = c.create_job(c.upload_mesh(mesh_file), method="td", episodes=10_000_000, **SMALL)
        while c.status(job)["state"] != "running":
            time.sleep(0.1)
    s.stop(signal.SIGTERM)
    assert s.proc.returncode == 0
    s = Server(data)
    try:
        with vcl.Client(s.address) as c:
            st = c.status(job)
            assert st["state"] in ("queued", "running") and "re-queued" in st.get("error", "")
            c.cancel(job)
    finally:
        s.stop()


def test_client_cli_plan_and_status(server, mesh_file):
    base = [sys.executable, "-m", "viewplan_client.cli"]
    r = subprocess.run(base + ["plan", str(mesh_file), "--address", server.address, "--method", "greedy",
                               "--cameras", "sphere:20", "--width", "96", "--height", "72", "--wait", "--json"],
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["coverage"] >= 1 - 1e-9 and doc["n_views"] == len(doc["views"]) and "job_id" in doc
    r = subprocess.run(base + ["status", doc["job_id"], "--address", server.address, "--json"],
                       capture_output=True, text=True, timeout=60)
    assert json.loads(r.stdout)["state"] == "succeeded"
    r = subprocess.run(base + ["plan", str(mesh_file), "--address", server.address, "--rcc", "1.5"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode != 0 and "INVALID_ARGUMENT" in r.stderr


def test_client_imports_without_the_renderer():
    code = "import sys, viewplan_client; assert 'pyrender' not in sys.modules and 'OpenGL' not in sys.modules"
    assert subprocess.run([sys.executable, "-c", code], env={**os.environ}).returncode == 0


def test_a_mesh_far_above_the_message_limit_uploads(server, tmp_path):
    path = tmp_path / "big.ply"
    trimesh.creation.icosphere(subdivisions=7).export(path)  # ~6 MB, above the 4 MiB message limit
    assert path.stat().st_size > 5 << 20
    with vcl.Client(server.address) as c:
        assert c.upload_mesh(path) == hashlib.sha256(path.read_bytes()).hexdigest()


def test_tls(tmp_path, mesh_file):
    key, cert = tmp_path / "key.pem", tmp_path / "cert.pem"
    subprocess.run(["openssl", "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key), "-out",
                    str(cert), "-days", "1", "-subj", "/CN=localhost", "-addext", "subjectAltName=IP:127.0.0.1"],
                   check=True, capture_output=True)
    s = Server(tmp_path / "data", "--tls-cert", str(cert), "--tls-key", str(key))
    try:
        with vcl.Client(s.address, root_certificates=cert.read_bytes()) as c:
            assert c.upload_mesh(mesh_file) == hashlib.sha256(mesh_file.read_bytes()).hexdigest()
        with vcl.Client(s.address, timeout=5) as plain, pytest.raises(vcl.ClientError):
            plain.list_jobs()  # a plaintext client cannot talk to the TLS port
    finally:
        s.stop()


def test_reflection_lists_the_service(server):
    import grpc
    from grpc_reflection.v1alpha import reflection_pb2, reflection_pb2_grpc

    stub = reflection_pb2_grpc.ServerReflectionStub(grpc.insecure_channel(server.address))
    reply = next(stub.ServerReflectionInfo(iter([reflection_pb2.ServerReflectionRequest(list_services="")])))
    names = {s.name for s in reply.list_services_response.service}
    assert {"viewplan.v1.ViewPlanner", "grpc.health.v1.Health"} <= names


def test_the_service_plans_tours_and_flights(server, mesh_file, tmp_path):
    with vcl.Client(server.address) as c:
        mesh_id = c.upload_mesh(mesh_file)
        job = c.create_job(mesh_id, method="greedy", tour_start=[0.0, 0.0, -5.0], max_flight_length=16.0, **SMALL)
        assert c.wait(job)["state"] == "succeeded"
        res = c.result(job)
        with pytest.raises(vcl.ClientError) as err:
            c.create_job(mesh_id, tour_start=[1.0, 2.0])
        assert err.value.code == "INVALID_ARGUMENT" and "spec.tour_start" in err.value.details
    assert sorted(res["order"]) == sorted(res["views"]) and len(res["flights"]) >= 2
    assert all(f["length"] <= 16.0 + 1e-9 for f in res["flights"])
    stub = pb_grpc.ViewPlannerStub(__import__("grpc").insecure_channel(server.address))
    typed = next(iter(stub.GetResult(pb.GetResultRequest(job_id=job)))).result
    assert list(typed.order) == res["order"] and typed.tour_length == pytest.approx(res["tour_length"])
    assert [list(f.views) for f in typed.flights] == [f["views"] for f in res["flights"]]
    out = tmp_path / "wp.csv"
    r = subprocess.run([sys.executable, "-m", "viewplan_client.cli", "export", job, "--address", server.address,
                        "--format", "csv", "--out", str(out)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    rows = out.read_text().splitlines()
    assert rows[0].startswith("seq,flight,kind,view") and sum(",view," in row for row in rows[1:]) == res["n_views"]


def test_the_service_plans_best_with_its_certificate(server, mesh_file):
    with vcl.Client(server.address) as c:
        job = c.create_job(c.upload_mesh(mesh_file), method="best", time_limit=10, beam_width=4, **SMALL)
        assert c.wait(job)["state"] == "succeeded"
        res = c.result(job)
    assert res["method"] == "best" and res["gap"] == res["n_views"] - res["lower_bound"] >= 0
    assert res["found_by"] and res["history"] and res["params"]["beam_width"] == 4
    stub = pb_grpc.ViewPlannerStub(__import__("grpc").insecure_channel(server.address))
    typed = next(iter(stub.GetResult(pb.GetResultRequest(job_id=job)))).result
    assert typed.lower_bound == res["lower_bound"] and typed.optimal == res["optimal"]
