"""Hostile clients against a real server on a loopback port: no file read for a client, bounded
work per request, no job lost to a signal or a race, finite replies, messages without internals."""

import contextlib
import json
import os
import re
import resource
import signal
import subprocess
import sys
import threading
import time

import grpc
import numpy as np
import pytest
import trimesh

import viewplan_client as vcl
from viewplan_proto.v1 import viewplan_pb2 as pb
from viewplan_proto.v1 import viewplan_pb2_grpc as pb_grpc

from .serving import SMALL, InProcess, Server, raw_upload


@pytest.fixture
def server(tmp_path):
    s = InProcess(tmp_path / "data", workers=1)
    yield s
    s.stop()


def create(address, **spec):
    stub = pb_grpc.ViewPlannerStub(grpc.insecure_channel(address))
    return stub.CreateJob(pb.CreateJobRequest(spec=pb.JobSpec(**spec)), timeout=30)


def refused(address, **spec) -> str:
    """The details of an INVALID_ARGUMENT answer to CreateJob with ``spec``."""
    with pytest.raises(grpc.RpcError) as err:
        create(address, **spec)
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT, err.value.details()
    return err.value.details()


def test_no_client_string_makes_the_server_read_a_file(server, mesh_file, tmp_path):
    cams = tmp_path / "cams.json"
    cams.write_text(json.dumps({"cameras": [{"position": [3, 0, 0], "look_at": [0, 0, 0]}]}))
    broken = tmp_path / "broken.json"
    broken.write_text('{"cameras": [{"position": ["secret-value", 0, 0], "forward": [1, 0, 0]}]}')
    with vcl.Client(server.address) as c:
        mesh_id = c.upload_mesh(mesh_file)
    names = [f"{cams}/", f"{cams}/.", str(cams), f"{cams}\x00", str(broken), str(tmp_path / "missing.json"),
             f"{tmp_path}/missing.JSON/", "sphere:10/../../etc/passwd", "sphere:10 ", "../cams.json"]
    for name in names:
        msg = refused(server.address, mesh_id=mesh_id, cameras=pb.CameraSpec(generator=name))
        assert msg.startswith("spec.cameras.generator: expected sphere:N"), msg
        assert str(tmp_path) not in msg and "Errno" not in msg and "secret" not in msg, msg


def test_many_watchers_of_a_huge_job_cost_the_server_no_work(tmp_path, mesh_file):
    s = InProcess(tmp_path / "data", workers=1)
    try:
        with vcl.Client(s.address) as c:
            mesh_id = c.upload_mesh(mesh_file)
            busy = c.create_job(mesh_id, method="td", episodes=10_000_000, time_limit=600, **SMALL)
            a = np.linspace(0, 2 * np.pi, 50_000)
            cams = [pb.Camera(position=[3 * np.cos(t), 3 * np.sin(t), 0.3], look_at=[0, 0, 0]) for t in a]
            big = create(s.address, mesh_id=mesh_id, cameras=pb.CameraSpec(list=pb.CameraList(cameras=cams)),
                         intrinsics=pb.Intrinsics(width=16, height=12)).job_id  # queued behind the busy one
            stub = pb_grpc.ViewPlannerStub(grpc.insecure_channel(s.address))
            streams = [stub.WatchJob(pb.WatchJobRequest(job_id=big)) for _ in range(40)]
            assert all(next(st).job.n_cameras == 50_000 for st in streams)
            before = resource.getrusage(resource.RUSAGE_SELF)
            time.sleep(3.0)  # ~400 watch polls: none may re-read or re-parse the 50,000-camera spec
            listed = stub.ListJobs(pb.ListJobsRequest())
            full = stub.GetJob(pb.GetJobRequest(job_id=big))
            after = resource.getrusage(resource.RUSAGE_SELF)
            cpu = (after.ru_utime + after.ru_stime) - (before.ru_utime + before.ru_stime)
            assert cpu < 1.5, cpu  # CPU seconds of this process (server and clients), not wall time
            assert len(full.spec.cameras.list.cameras) == 50_000 and full.n_cameras == 50_000
            assert [j.n_cameras for j in listed.jobs] == [0, 50_000] and not listed.jobs[1].spec.cameras.list.cameras
            for st in streams:
                st.cancel()
            c.cancel(big)
            c.cancel(busy)
    finally:
        s.stop()


@pytest.mark.parametrize("first, second", [(signal.SIGINT, signal.SIGINT), (signal.SIGTERM, signal.SIGINT)])
def test_signals_to_the_process_group_requeue_running_jobs(tmp_path, mesh_file, first, second):
    data = tmp_path / "data"
    proc = subprocess.Popen([sys.executable, "-m", "viewplan_server", "--address", "127.0.0.1:0", "--data-dir",
                             str(data)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)  # its own group, as a terminal or systemd runs it
    address = re.search(r"listening on (127\.0\.0\.1:\d+)", proc.stdout.readline()).group(1)
    with vcl.Client(address) as c:
        job = c.create_job(c.upload_mesh(mesh_file), method="td", episodes=10_000_000, time_limit=600, **SMALL)
        deadline = time.time() + 60
        while c.status(job)["state"] != "running" and time.time() < deadline:
            time.sleep(0.1)
        watch = pb_grpc.ViewPlannerStub(grpc.insecure_channel(address)).WatchJob(pb.WatchJobRequest(job_id=job))
        next(watch)
        os.killpg(proc.pid, first)
        time.sleep(0.3)
        with contextlib.suppress(ProcessLookupError):  # a second Ctrl-C while stopping (unless it is done)
            os.killpg(proc.pid, second)
        assert proc.wait(timeout=30) == 0
        watch.cancel()
    s = Server(data)
    try:
        with vcl.Client(s.address) as c:
            st = c.status(job)
            assert st["state"] in ("queued", "running") and "re-queued" in st.get("error", ""), st.get("error")
            assert st["attempts"] <= 1
            c.cancel(job)
    finally:
        s.stop()


def race(c, mesh_id) -> list[tuple[str, str]]:
    """Five CreateJobs and one DeleteMesh at once: (call, job id or status name) of each."""
    outcomes = []

    def call(what, f):
        try:
            outcomes.append((what, f() or "ok"))
        except vcl.ClientError as exc:
            outcomes.append((what, exc.code))

    calls = [("job", lambda: c.create_job(mesh_id, **SMALL))] * 3 + [("delete", lambda: c.delete_mesh(mesh_id))] + \
        [("job", lambda: c.create_job(mesh_id, **SMALL))] * 2
    threads = [threading.Thread(target=call, args=a) for a in calls]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    return outcomes


def test_a_deleted_mesh_never_has_a_queued_job(server, mesh_file):
    with vcl.Client(server.address) as c:
        for k in range(5):
            outcomes = race(c, c.upload_mesh(trimesh.creation.icosphere(subdivisions=2, radius=1 + 0.01 * k)))
            jobs = [v for what, v in outcomes if what == "job" and len(v) == 32]
            # a job queued first makes the delete wait (in use); a delete first leaves nothing to queue on
            assert (("delete", "ok") in outcomes) != bool(jobs), outcomes
            for j in jobs:
                c.cancel(j)


def vm_hwm_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        return next(int(line.split()[1]) for line in f if line.startswith("VmHWM")) / 1024


@pytest.fixture(scope="module")
def dense_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("dense") / "dense.ply"
    trimesh.creation.icosphere(subdivisions=7).export(path)  # 327,680 faces, a 6 MB binary PLY
    return path


@pytest.mark.xdist_group("dense")  # shares a module fixture
def test_meshes_are_parsed_outside_the_server_process(tmp_path, dense_file):
    size_mb = dense_file.stat().st_size / 2**20
    s = Server(tmp_path / "data")
    try:
        with vcl.Client(s.address) as c:
            before = vm_hwm_mb(s.proc.pid)
            mesh_id = c.upload_mesh(dense_file)
            for _ in range(4):
                c.create_job(mesh_id, cameras="sphere:10", width=32, height=24)
            grown = vm_hwm_mb(s.proc.pid) - before
            assert grown < 4 * size_mb, (grown, size_mb)  # parsing takes ~18x the file; uploads pass through
    finally:
        s.stop()


@pytest.mark.xdist_group("dense")  # shares a module fixture
def test_stored_meshes_pixels_and_job_time_are_bounded(tmp_path, dense_file):
    size_mb = dense_file.stat().st_size / 2**20
    s = Server(tmp_path / "data", "--max-store-mb", str(2.5 * size_mb), "--max-job-seconds", "3")
    try:
        with vcl.Client(s.address) as c:
            mesh_id = c.upload_mesh(dense_file)
            with pytest.raises(vcl.ResourceExhausted, match="MiB"):  # the store's quota
                c.upload_mesh(trimesh.creation.icosphere(subdivisions=7, radius=2.0))
            with pytest.raises(vcl.InvalidArgument, match=r"spec\.cameras: .*pixels"):
                c.create_job(mesh_id, cameras="sphere:100000", width=8192, height=8192)
            t = time.time()
            slow = c.create_job(mesh_id, cameras="sphere:3000", width=640, height=480, time_limit=1)
            job = c.wait(slow, timeout=120)
            assert job["state"] == "failed" and "3 s" in job["error"] and time.time() - t < 60, job
    finally:
        s.stop()


def test_extreme_numbers_are_refused_by_request_path(server, mesh_file):
    with vcl.Client(server.address) as c:
        mesh_id = c.upload_mesh(mesh_file)
    base = dict(mesh_id=mesh_id, cameras=pb.CameraSpec(generator="sphere:10"),
                intrinsics=pb.Intrinsics(width=32, height=24))
    cam = {"position": [3, 0, 0], "look_at": [0, 0, 0]}
    cases = [({"tour_start": [1e155, 0, 0]}, "spec.tour_start:"),
             ({"intrinsics": pb.Intrinsics(width=32, height=24, yfov_deg=1e-300)}, "spec.intrinsics.yfov_deg:"),
             ({"tour_margin": 1e300}, "spec.tour_margin:"),
             ({"max_flight_length": 1e300}, "spec.max_flight_length:"),
             ({"seed": 2**64 - 1}, "spec.seed: must be an integer in [0, 2**63 - 1]"),
             ({"cameras": pb.CameraSpec(list=pb.CameraList(cameras=[pb.Camera(**cam, yfov_deg=1e-300)]))},
              "spec.cameras.list.cameras[0].yfov_deg:"),
             ({"cameras": pb.CameraSpec(list=pb.CameraList(cameras=[pb.Camera(**cam), pb.Camera(
                 position=[1e300, 0, 0], look_at=[0, 0, 0])]))}, "spec.cameras.list.cameras[1].position:"),
             ({"cameras": pb.CameraSpec(list=pb.CameraList(cameras=[pb.Camera(position=[1, 2], look_at=[0, 0, 0])]))},
              "spec.cameras.list.cameras[0].position:"),
             ({"cameras": pb.CameraSpec(list=pb.CameraList(cameras=[pb.Camera(**cam, znear=5, zfar=1)]))},
              "spec.cameras.list.cameras[0].zfar:"),
             ({"cameras": pb.CameraSpec(list=pb.CameraList(cameras=[pb.Camera(position=[1, 0, 0],
                                                                               look_at=[1, 0, 0])]))},
              "spec.cameras.list.cameras[0].look_at:")]
    for change, path in cases:
        msg = refused(server.address, **{**base, **change})
        assert msg.startswith(path), (change, msg)
        assert "Error(" not in msg and "inf" not in msg.lower() and "nan" not in msg.lower(), msg
    stub = pb_grpc.ViewPlannerStub(grpc.insecure_channel(server.address))
    with pytest.raises(grpc.RpcError) as err:
        stub.ListJobs(pb.ListJobsRequest(page_token=("[" * 100_000).encode().hex()))
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and err.value.details().startswith("page_token:")


def test_messages_hold_no_reprs_and_the_token_need_not_be_on_a_command_line(tmp_path, mesh_file):
    token = tmp_path / "token"
    token.write_text("s3cret\n")
    s = Server(tmp_path / "data", "--token-file", str(token))
    try:
        assert "s3cret" not in " ".join(s.proc.args)
        with vcl.Client(s.address, token="s3cret") as c:
            assert c.list_jobs() == []
            gltf = trimesh.creation.box().export(file_type="gltf")  # its buffer is a second file
            with pytest.raises(vcl.InvalidArgument) as err:
                c.upload_mesh(gltf["model.gltf"], filename="box.gltf")
            assert "Resolver" not in err.value.details and "<file>" not in err.value.details, err.value.details
        env = {**os.environ, "VIEWPLAN_TOKEN": "s3cret"}
        r = subprocess.run([sys.executable, "-m", "viewplan_client.cli", "list", "--address", s.address],
                           capture_output=True, text=True, env=env, timeout=60)
        assert r.returncode == 0 and json.loads(r.stdout) == [], r.stderr
        r = subprocess.run([sys.executable, "-m", "viewplan_client.cli", "list", "--address", s.address,
                            "--token-file", str(token)], capture_output=True, text=True, timeout=60)
        assert r.returncode == 0, r.stderr
    finally:
        s.stop()


def test_a_camera_file_named_by_the_cli_client_is_read_locally(server, mesh_file, tmp_path):
    cams = tmp_path / "cams.txt"  # any local file, whatever its name
    cams.write_text(json.dumps({"cameras": [{"position": [3 * np.cos(a), 3 * np.sin(a), 0.5], "look_at": [0, 0, 0]}
                                            for a in np.linspace(0, 6.2, 12)]}))
    base = [sys.executable, "-m", "viewplan_client.cli", "plan", str(mesh_file), "--address", server.address,
            "--width", "64", "--height", "48", "--wait"]
    r = subprocess.run(base + ["--cameras", str(cams)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["n_candidates"] == 12
    r = subprocess.run(base + ["--cameras", f"{cams}.json/"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 1 and "cannot read" in r.stderr  # refused here, never sent as a name


def test_raw_garbage_uploads_name_the_chunk(server):
    with pytest.raises(grpc.RpcError) as err:
        raw_upload(server.address, b"\x00" * 300, "part.stl")
    assert err.value.code() == grpc.StatusCode.INVALID_ARGUMENT and err.value.details().startswith("chunk:")
