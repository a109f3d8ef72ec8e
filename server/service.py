"""The ViewPlanner servicer: thin translation between protobuf and the library and store."""

from __future__ import annotations

import contextlib
import hashlib
import os
import threading
import time
from pathlib import Path

from viewplan import mesh as vm
from viewplan import pipeline
from viewplan.errors import InvalidInputError, MeshError
from viewplan_client.v1 import viewplan_pb2 as pb
from viewplan_client.v1 import viewplan_pb2_grpc as pb_grpc

from . import convert
from . import store as st
from .errors import BadRequest, FailedPrecondition, NotFound, ResourceExhausted, mapped

CHUNK = 1 << 20  # 1 MiB, the most a chunk may carry either way
WATCH_POLL_S = 0.3


def _page(list_rows, request) -> tuple[list[dict], str]:
    """One page of a list RPC and the token of the next ("" after the last)."""
    n = convert.page_size(request.page_size)
    rows = list_rows(convert.after_token(request.page_token), n + 1)
    return rows[:n], convert.page_token(rows[n - 1]) if len(rows) > n else ""


class Slots:
    """At most ``n`` holders at once; one more is refused at once (RESOURCE_EXHAUSTED)."""

    def __init__(self, n: int, what: str):
        self._sem, self.n, self.what = threading.BoundedSemaphore(n), n, what

    @contextlib.contextmanager
    def hold(self):
        if not self._sem.acquire(blocking=False):
            raise ResourceExhausted(f"{self.n} {self.what} streams are open, the most this server allows; retry later")
        try:
            yield
        finally:
            self._sem.release()


class ViewPlanner(pb_grpc.ViewPlannerServicer):
    def __init__(self, store: st.Store, manager, max_mesh_mb: float = 256.0, max_queued: int = 64,
                 max_watchers: int = 256, max_uploads: int = 16, max_job_seconds: float = 3600.0):
        self.store, self.manager = store, manager
        self.max_mesh_bytes, self.max_queued = int(max_mesh_mb * (1 << 20)), max_queued
        self.watchers, self.uploads = Slots(max_watchers, "WatchJob"), Slots(max_uploads, "UploadMesh")
        self.max_job_seconds = max_job_seconds

    @mapped
    def UploadMesh(self, request_iterator, context):
        with self.uploads.hold():
            return self._upload(request_iterator)

    def _upload(self, request_iterator):
        first = next(request_iterator, None)
        if first is None or first.WhichOneof("part") != "header":
            raise BadRequest("upload: the first message must be a header")
        head = first.header
        suffix = Path(head.filename).suffix.lower()
        if suffix not in vm.SUPPORTED_SUFFIXES:
            raise BadRequest(f"header.filename: unsupported format {suffix!r}")
        if head.total_size > self.max_mesh_bytes:
            raise ResourceExhausted(f"mesh of {head.total_size} bytes exceeds the limit of {self.max_mesh_bytes}")
        tmp = self.store.root / "uploads" / f"{os.getpid()}-{time.monotonic_ns()}{suffix}"
        digest, size = hashlib.sha256(), 0
        try:
            with open(tmp, "wb") as f:
                for msg in request_iterator:
                    data = msg.chunk
                    if msg.WhichOneof("part") != "chunk" or len(data) > CHUNK:
                        raise BadRequest("upload: after the header, only chunks of at most 1 MiB")
                    size += len(data)
                    if size > head.total_size:
                        raise BadRequest(f"upload: more than the declared {head.total_size} bytes")
                    digest.update(data)
                    f.write(data)
            if size != head.total_size:
                raise BadRequest(f"upload truncated: got {size} of {head.total_size} bytes")
            if digest.hexdigest() != head.sha256.lower():
                raise BadRequest("header.sha256: does not match the uploaded bytes (corrupt chunk?)")
            mesh_id = digest.hexdigest()
            known = self.store.get_mesh(mesh_id)
            if known:
                return pb.UploadMeshResponse(mesh_id=mesh_id, already_stored=True, faces=known["faces"],
                                             vertices=known["vertices"])
            mesh = vm.load(tmp, name=Path(head.filename).name)  # MeshError -> INVALID_ARGUMENT; nothing stored
            os.replace(tmp, self.store.mesh_path(mesh_id, head.filename))
            self.store.add_mesh(mesh_id, head.filename, size, mesh.n_faces, len(mesh.vertices))
            return pb.UploadMeshResponse(mesh_id=mesh_id, faces=mesh.n_faces, vertices=len(mesh.vertices))
        finally:
            tmp.unlink(missing_ok=True)

    @mapped
    def CreateJob(self, request, context):
        job = convert.spec_from_proto(request.spec)
        if not request.spec.HasField("time_limit") and job.spec.time_limit > self.max_job_seconds:
            job = convert.StoredJob(job.mesh_id, job.spec.replace(time_limit=self.max_job_seconds))  # unset: the cap
        if job.spec.time_limit > self.max_job_seconds:
            raise BadRequest(f"spec.time_limit: at most {self.max_job_seconds:g} seconds on this server, "
                             f"got {job.spec.time_limit:g}")
        meta = self.store.get_mesh(job.mesh_id)
        if meta is None:
            raise NotFound(f"spec.mesh_id: no mesh {job.mesh_id!r}; upload it first")
        try:
            mesh = vm.load(self.store.mesh_path(job.mesh_id, meta["filename"]), name=meta["filename"])
        except MeshError as exc:
            raise FailedPrecondition(f"stored mesh is unreadable: {exc}") from None
        try:
            pipeline.cameras_for(job.spec, mesh)  # bad cameras fail here, not later in a worker
        except InvalidInputError as exc:
            raise convert.at_request_path(exc) from None
        job = self.store.create_job(job.to_dict(), self.max_queued)
        if job is None:
            raise ResourceExhausted(f"the job queue is full ({self.max_queued} queued); retry later")
        self.manager.wake.set()
        return convert.job_to_proto(job)

    def _job(self, job_id: str) -> dict:
        job = self.store.get_job(job_id)
        if job is None:
            raise NotFound(f"job_id: no job {job_id!r}")
        return job

    @mapped
    def GetJob(self, request, context):
        return convert.job_to_proto(self._job(request.job_id))

    @mapped
    def ListJobs(self, request, context):
        jobs, token = _page(self.store.list_jobs, request)
        return pb.ListJobsResponse(jobs=[convert.job_to_proto(j, summary=True) for j in jobs], next_page_token=token)

    @mapped
    def DeleteJob(self, request, context):
        job = self._job(request.job_id)
        if not self.store.delete_job(job["id"]):
            raise FailedPrecondition(f"job_id: job {job['id']} is {job['state']}; cancel it or wait for it to end")
        return pb.DeleteJobResponse()

    @mapped
    def ListMeshes(self, request, context):
        meshes, token = _page(self.store.list_meshes, request)
        return pb.ListMeshesResponse(meshes=[convert.mesh_to_proto(m) for m in meshes], next_page_token=token)

    @mapped
    def DeleteMesh(self, request, context):
        outcome = self.store.delete_mesh(request.mesh_id)
        if outcome == "missing":
            raise NotFound(f"mesh_id: no mesh {request.mesh_id!r}")
        if outcome == "in use":
            raise FailedPrecondition(f"mesh_id: a queued or running job uses mesh {request.mesh_id}")
        return pb.DeleteMeshResponse()

    @mapped
    def CancelJob(self, request, context):
        job = self._job(request.job_id)
        if job["state"] in st.TERMINAL:
            raise FailedPrecondition(f"job {job['id']} already {job['state']}")
        return convert.job_to_proto(self.store.request_cancel(job["id"]))

    @mapped
    def WatchJob(self, request, context):
        with self.watchers.hold():
            job = self._job(request.job_id)
            last = None
            while context.is_active():
                if job["updated"] != last:
                    last = job["updated"]
                    yield pb.JobEvent(job=convert.job_to_proto(job, summary=True))
                if job["state"] in st.TERMINAL:
                    return
                time.sleep(WATCH_POLL_S)
                if not context.is_active():  # the client left (or the server stops): no more queries
                    return
                job = self._job(request.job_id)

    @mapped
    def GetResult(self, request, context):
        job = self._job(request.job_id)
        if job["state"] != st.SUCCEEDED:
            raise FailedPrecondition(f"job {job['id']} is {job['state']}, not succeeded"
                                     + (f": {job['error']}" if job["error"] else ""))
        yield pb.ResultChunk(result=convert.result_to_proto(self.store.result(job["id"])))
        if request.include_visibility:
            path = self.store.visibility_path(job["id"])
            total = path.stat().st_size
            with open(path, "rb") as f:
                offset = 0
                while chunk := f.read(CHUNK):
                    yield pb.ResultChunk(visibility=pb.VisibilityChunk(offset=offset, total_size=total, data=chunk))
                    offset += len(chunk)
