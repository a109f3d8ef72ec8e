"""The ViewPlanner servicer: thin translation between protobuf and the library and store."""

from __future__ import annotations

import collections
import contextlib
import hashlib
import os
import threading
import time
from pathlib import Path

from viewplan import cameras as vc
from viewplan import mesh as vm
from viewplan.errors import InvalidInputError
from viewplan_proto.v1 import viewplan_pb2 as pb
from viewplan_proto.v1 import viewplan_pb2_grpc as pb_grpc

from . import convert, ingest
from . import store as st
from .config import ServerConfig
from .errors import BadRequest, FailedPrecondition, NotFound, ResourceExhausted, ServiceError, Unavailable, mapped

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


#: A watched job's latest summary: its ``updated`` time, the reply, and whether it has ended.
Seen = collections.namedtuple("Seen", "updated job terminal")


class Changes(threading.Thread):
    """One thread polls the store for the jobs that streams watch and hands each changed job, as a
    summary reply, to all of them: a watch stream costs no query of its own, however many are open."""

    def __init__(self, store: st.Store, poll_s: float = WATCH_POLL_S):
        super().__init__(daemon=True, name="watch-poll")
        self._store, self._poll_s = store, poll_s
        self._cond = threading.Condition()
        self._watched: collections.Counter = collections.Counter()
        self._latest: dict[str, Seen | None] = {}
        self._halt = threading.Event()

    @contextlib.contextmanager
    def watch(self, job_id: str):
        """Follow ``job_id`` while the block runs; NotFound when no such job is stored."""
        rows = self._store.summaries([job_id])
        if job_id not in rows:
            raise NotFound(f"job_id: no job {job_id!r}")
        with self._cond:
            self._watched[job_id] += 1
            if self._latest.get(job_id) is None or rows[job_id]["updated"] > self._latest[job_id].updated:
                self._latest[job_id] = _seen(rows[job_id])
        try:
            yield
        finally:
            with self._cond:
                self._watched[job_id] -= 1
                if self._watched[job_id] <= 0:
                    del self._watched[job_id]
                    self._latest.pop(job_id, None)

    def next(self, job_id: str, updated: float | None, timeout: float) -> Seen | None:
        """The job's summary once it differs from the one of time ``updated`` (or after ``timeout``:
        the same one); None once the job is gone or the server stops."""
        with self._cond:
            self._cond.wait_for(lambda: self._halt.is_set() or (self._latest.get(job_id) or Seen(0, 0, 0)).updated
                                != updated, timeout)
            return None if self._halt.is_set() else self._latest.get(job_id)

    def run(self) -> None:
        while not self._halt.wait(self._poll_s):
            with self._cond:
                ids = list(self._watched)
            if not ids:
                continue
            rows = self._store.summaries(ids)
            with self._cond:
                for job_id in ids:
                    if job_id not in self._watched:
                        continue
                    row, last = rows.get(job_id), self._latest.get(job_id)
                    if row is None:
                        self._latest[job_id] = None
                    elif last is None or row["updated"] > last.updated:
                        self._latest[job_id] = _seen(row)
                self._cond.notify_all()

    @property
    def stopped(self) -> bool:
        return self._halt.is_set()

    def stop(self) -> None:
        self._halt.set()
        with self._cond:
            self._cond.notify_all()


def _seen(row: dict) -> Seen:
    return Seen(row["updated"], convert.job_to_proto(row), row["state"] in st.TERMINAL)


class ViewPlanner(pb_grpc.ViewPlannerServicer):
    def __init__(self, store: st.Store, manager, config: ServerConfig):
        self.store, self.manager, self.config = store, manager, config
        self.watchers = Slots(config.max_watchers, "WatchJob")
        self.uploads = Slots(config.max_uploads, "UploadMesh")
        self.changes = Changes(store)
        self.changes.start()
        self.parsers = ingest.Parsers()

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
            raise BadRequest(f"header.filename: unsupported format; use one of {', '.join(vm.SUPPORTED_SUFFIXES)}")
        limit = self.config.max_mesh_bytes
        if head.total_size > limit:
            raise ResourceExhausted(f"header.total_size: {head.total_size} bytes exceeds the limit of {limit}")
        if self.store.stored_bytes() + head.total_size > self.config.max_store_bytes:
            raise self._store_full()
        tmp = self.store.root / "uploads" / f"{os.getpid()}-{time.monotonic_ns()}{suffix}"
        arrays = tmp.with_suffix(".npz")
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
            parsed = self.parsers.parse(tmp, arrays, Path(head.filename).name)  # in a child process: nothing stored
            if "error" in parsed:
                raise InvalidInputError(parsed["error"], "chunk")
            if "internal" in parsed:
                raise ServiceError(parsed["internal"])
            os.replace(arrays, self.store.arrays_path(mesh_id))
            os.replace(tmp, self.store.mesh_path(mesh_id, head.filename))
            if not self.store.add_mesh(mesh_id, head.filename, size, parsed["faces"], parsed["vertices"],
                                       parsed["arrays_size"], self.config.max_store_bytes):
                self.store.mesh_path(mesh_id, head.filename).unlink(missing_ok=True)
                self.store.arrays_path(mesh_id).unlink(missing_ok=True)
                raise self._store_full()
            return pb.UploadMeshResponse(mesh_id=mesh_id, faces=parsed["faces"], vertices=parsed["vertices"])
        finally:
            tmp.unlink(missing_ok=True)
            arrays.unlink(missing_ok=True)

    def _store_full(self) -> ResourceExhausted:
        return ResourceExhausted(f"the stored meshes would exceed this server's {self.config.max_store_mb:g} MiB; "
                                 "delete meshes (DeleteMesh) or ask its operator")

    @mapped
    def CreateJob(self, request, context):
        job = convert.spec_from_proto(request.spec)
        cap = self.config.max_job_seconds
        if not request.spec.HasField("time_limit") and job.spec.time_limit > cap:
            job = convert.StoredJob(job.mesh_id, job.spec.replace(time_limit=cap))  # unset: the cap
        if job.spec.time_limit > cap:
            raise BadRequest(f"spec.time_limit: at most {cap:g} seconds on this server, got {job.spec.time_limit:g}")
        if isinstance(job.spec.cameras, dict):
            try:
                n = len(vc.from_document(job.spec.cameras, job.spec.width, job.spec.height, job.spec.yfov_deg))
            except InvalidInputError as exc:
                raise convert.at_request_path(exc) from None
        else:
            n = vc.parse_generator(job.spec.cameras)[1]
        pixels = n * job.spec.width * job.spec.height
        if pixels > self.config.max_job_pixels:
            raise BadRequest(f"spec.cameras: {n} cameras of {job.spec.width}x{job.spec.height} pixels make "
                             f"{pixels:.3g} pixels; this server renders at most {self.config.max_job_pixels:.3g} "
                             "per job (fewer cameras or smaller images)")
        row = self.store.create_job(job.to_dict(), convert.replies(job), self.config.max_queued)
        if row == "no mesh":
            raise NotFound(f"spec.mesh_id: no mesh {job.mesh_id!r}; upload it first")
        if row == "queue full":
            raise ResourceExhausted(f"the job queue is full ({self.config.max_queued} queued); retry later")
        self.manager.wake.set()
        return convert.job_to_proto(row)

    def _job(self, job_id: str, summary: bool = True) -> dict:
        """The job's reply row; a summary (no explicit camera list) unless the reply carries the whole spec."""
        job = self.store.reply_row(job_id, summary)
        if job is None:
            raise NotFound(f"job_id: no job {job_id!r}")
        return job

    @mapped
    def GetJob(self, request, context):
        return convert.job_to_proto(self._job(request.job_id, summary=False))

    @mapped
    def ListJobs(self, request, context):
        jobs, token = _page(self.store.list_jobs, request)
        return pb.ListJobsResponse(jobs=[convert.job_to_proto(j) for j in jobs], next_page_token=token)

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
        with self.watchers.hold(), self.changes.watch(request.job_id):
            updated = None
            while context.is_active():
                seen = self.changes.next(request.job_id, updated, timeout=1.0)
                if seen is None:
                    if self.changes.stopped:
                        raise Unavailable("the server is stopping; watch again after it restarts")
                    raise NotFound(f"job_id: job {request.job_id!r} was deleted")
                if seen.updated != updated:
                    updated = seen.updated
                    yield pb.JobEvent(job=seen.job)
                    if seen.terminal:
                        return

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
