"""``Client``: upload meshes, create and watch jobs, fetch results as plain Python/numpy objects."""

from __future__ import annotations

import hashlib
import io
import json
import sys
from pathlib import Path

import grpc
import numpy as np

from viewplan_proto.v1 import viewplan_pb2 as pb
from viewplan_proto.v1 import viewplan_pb2_grpc as pb_grpc

CHUNK = 1 << 20
STATE_NAMES = {pb.JOB_STATE_QUEUED: "queued", pb.JOB_STATE_RUNNING: "running", pb.JOB_STATE_SUCCEEDED: "succeeded",
               pb.JOB_STATE_FAILED: "failed", pb.JOB_STATE_CANCELLED: "cancelled"}
TERMINAL = ("succeeded", "failed", "cancelled")


class ClientError(Exception):
    """An RPC failed; ``code`` is the gRPC status name (e.g. ``INVALID_ARGUMENT``)."""

    def __init__(self, code: str, details: str):
        super().__init__(f"{code}: {details}")
        self.code, self.details = code, details


class InvalidArgument(ClientError):
    pass


class NotFound(ClientError):
    pass


class ResourceExhausted(ClientError):
    pass


class Unauthenticated(ClientError):
    pass


class FailedPrecondition(ClientError):
    pass


_ERRORS = {"INVALID_ARGUMENT": InvalidArgument, "NOT_FOUND": NotFound, "RESOURCE_EXHAUSTED": ResourceExhausted,
           "UNAUTHENTICATED": Unauthenticated, "FAILED_PRECONDITION": FailedPrecondition}


def _raise(err: grpc.RpcError):
    code = err.code().name
    raise _ERRORS.get(code, ClientError)(code, err.details() or "") from None


def job_dict(job: pb.Job) -> dict:
    p = job.progress
    out = {"job_id": job.job_id, "state": STATE_NAMES.get(job.state, "unknown"),
           "progress": {"stage": p.stage, "fraction": p.fraction, "episode": p.episode,
                        "current_views": p.current_views, "best_views": p.best_views},
           "method": job.spec.method, "mesh_id": job.spec.mesh_id, "attempts": job.attempts,
           "created_at": job.created_at, "updated_at": job.updated_at}
    if job.error:
        out["error"] = job.error
    return out


class Client:
    """Talk to a ``viewplan serve`` instance.

    Parameters
    ----------
    address : str
        ``host:port``.
    token : str, optional
        Bearer token, when the server requires one.
    root_certificates : bytes, optional
        PEM CA certificates: connect with TLS.
    """

    def __init__(self, address: str = "127.0.0.1:50051", token: str | None = None,
                 root_certificates: bytes | None = None, timeout: float = 60.0):
        if root_certificates is not None:
            self._channel = grpc.secure_channel(address, grpc.ssl_channel_credentials(root_certificates))
        else:
            self._channel = grpc.insecure_channel(address)
        self._stub = pb_grpc.ViewPlannerStub(self._channel)
        self._metadata = (("authorization", f"Bearer {token}"),) if token else ()
        self.timeout = timeout

    def close(self) -> None:
        self._channel.close()

    def __enter__(self) -> Client:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _call(self, method, request, timeout=None):
        try:
            return method(request, metadata=self._metadata, timeout=timeout or self.timeout)
        except grpc.RpcError as err:
            _raise(err)

    def health(self) -> str:
        from grpc_health.v1 import health_pb2, health_pb2_grpc

        stub = health_pb2_grpc.HealthStub(self._channel)
        try:
            status = stub.Check(health_pb2.HealthCheckRequest(service=""), timeout=5).status
        except grpc.RpcError as err:
            _raise(err)
        return health_pb2.HealthCheckResponse.ServingStatus.Name(status)

    def upload_mesh(self, mesh, filename: str | None = None, chunk_size: int = CHUNK) -> str:
        """Upload a mesh file path, bytes, or a ``trimesh.Trimesh``; returns the mesh id."""
        if hasattr(mesh, "export"):  # a trimesh object, exported as binary PLY
            data, filename = mesh.export(file_type="ply"), filename or "mesh.ply"
        elif isinstance(mesh, (bytes, bytearray)):
            data = bytes(mesh)
            if not filename:
                raise ValueError("filename (for its format suffix) is required with raw bytes")
        else:
            data, filename = Path(mesh).read_bytes(), filename or Path(mesh).name
        header = pb.MeshHeader(filename=filename, total_size=len(data), sha256=hashlib.sha256(data).hexdigest())
        chunk_size = max(1, min(chunk_size, CHUNK))

        def requests():
            yield pb.UploadMeshRequest(header=header)
            for k in range(0, len(data), chunk_size):
                yield pb.UploadMeshRequest(chunk=data[k:k + chunk_size])

        return self._call(self._stub.UploadMesh, requests(), timeout=max(self.timeout, 600)).mesh_id

    def create_job(self, mesh_id: str, method: str | None = None, cameras=None, width: int | None = None,
                   height: int | None = None, yfov_deg: float | None = None, rcc: float | None = None,
                   seed: int | None = None, episodes: int | None = None, min_pixels: int | None = None,
                   time_limit: float | None = None, prune: bool = False, visibility_only: bool = False,
                   visibility: str | None = None, max_range: float | None = None,
                   max_incidence_deg: float | None = None, min_resolution: float | None = None,
                   start: str | None = None, protocol: str | None = None, tour: bool = False, tour_start=None,
                   tour_closed: bool | None = None,
                   tour_margin: float | None = None, max_flight_length: float | None = None,
                   beam_width: int | None = None, views_per_face: int | None = None, up: str | None = None,
                   ground=None, min_altitude: float | None = None, gimbal_pitch=None, camera: str | None = None,
                   gsd_mm: float | None = None, metres_per_unit: float | None = None,
                   min_clearance: float | None = None, max_waypoints: int | None = None,
                   triangulation_angle=None, max_altitude: float | None = None) -> str:
        """Queue a job. ``None`` leaves a field unset: the server's default applies (documented in
        the proto). ``cameras`` is a generator spec (``sphere:N``), a list of dicts (``position``,
        ``forward`` or ``look_at``, optional ``up``, ``yfov_deg``, ``znear``, ``zfar``), or a
        camera JSON document (``{"cameras": [...]}``, docs/formats.md)."""
        if isinstance(cameras, dict):
            cameras = cameras.get("cameras", [])
        if cameras is None:
            camera_spec = pb.CameraSpec()
        elif isinstance(cameras, str):
            camera_spec = pb.CameraSpec(generator=cameras)
        else:
            camera_spec = pb.CameraSpec(list=pb.CameraList(cameras=[pb.Camera(**c) for c in cameras]))
        intr = pb.Intrinsics(**{k: v for k, v in (("width", width), ("height", height), ("yfov_deg", yfov_deg))
                                if v is not None})
        optional = {k: v for k, v in (("rcc", rcc), ("seed", seed), ("episodes", episodes),
                                      ("min_pixels", min_pixels), ("time_limit", time_limit),
                                      ("max_range", max_range), ("max_incidence_deg", max_incidence_deg),
                                      ("min_resolution", min_resolution), ("method", method),
                                      ("visibility", visibility), ("start", start), ("protocol", protocol),
                                      ("tour_closed", tour_closed),
                                      ("tour_margin", tour_margin), ("max_flight_length", max_flight_length),
                                      ("beam_width", beam_width), ("views_per_face", views_per_face),
                                      ("up", up), ("ground", None if ground is None else str(ground)),
                                      ("min_altitude", min_altitude), ("camera", camera), ("gsd_mm", gsd_mm),
                                      ("metres_per_unit", metres_per_unit), ("min_clearance", min_clearance),
                                      ("max_waypoints", max_waypoints), ("max_altitude", max_altitude))
                    if v is not None}
        spec = pb.JobSpec(mesh_id=mesh_id, cameras=camera_spec, intrinsics=intr, prune=prune,
                          visibility_only=visibility_only, tour=tour, tour_start=tour_start or (),
                          gimbal_pitch=gimbal_pitch or (), triangulation_angle=triangulation_angle or (),
                          **optional)
        return self._call(self._stub.CreateJob, pb.CreateJobRequest(spec=spec)).job_id

    def status(self, job_id: str) -> dict:
        return job_dict(self._call(self._stub.GetJob, pb.GetJobRequest(job_id=job_id)))

    def list_jobs(self, page_size: int = 0) -> list[dict]:
        """Every job (summaries: an explicit camera list is left out), oldest first, page by page."""
        return [job_dict(j) for j in self._pages(self._stub.ListJobs, pb.ListJobsRequest, "jobs", page_size)]

    def delete_job(self, job_id: str) -> None:
        self._call(self._stub.DeleteJob, pb.DeleteJobRequest(job_id=job_id))

    def list_meshes(self, page_size: int = 0) -> list[dict]:
        return [{"mesh_id": m.mesh_id, "filename": m.filename, "size": m.size, "faces": m.faces,
                 "vertices": m.vertices, "created_at": m.created_at}
                for m in self._pages(self._stub.ListMeshes, pb.ListMeshesRequest, "meshes", page_size)]

    def delete_mesh(self, mesh_id: str) -> None:
        self._call(self._stub.DeleteMesh, pb.DeleteMeshRequest(mesh_id=mesh_id))

    def _pages(self, rpc, request_type, field: str, page_size: int):
        token = ""
        while True:
            reply = self._call(rpc, request_type(page_size=page_size, page_token=token))
            yield from getattr(reply, field)
            token = reply.next_page_token
            if not token:
                return

    def cancel(self, job_id: str) -> dict:
        return job_dict(self._call(self._stub.CancelJob, pb.CancelJobRequest(job_id=job_id)))

    def watch(self, job_id: str, timeout: float | None = None):
        """Yield job dicts as the job progresses, until it ends."""
        try:
            for event in self._stub.WatchJob(pb.WatchJobRequest(job_id=job_id), metadata=self._metadata,
                                             timeout=timeout):
                yield job_dict(event.job)
        except grpc.RpcError as err:
            _raise(err)

    def wait(self, job_id: str, progress: bool = False, timeout: float | None = None) -> dict:
        """Block until the job ends; with ``progress``, draw a progress bar on stderr."""
        bar, last = None, None
        if progress:
            try:
                from tqdm import tqdm

                bar = tqdm(total=1.0, file=sys.stderr, unit="job", bar_format="{l_bar}{bar}| {postfix}")
            except ImportError:
                bar = None
        for job in self.watch(job_id, timeout):
            last = job
            if bar is not None:
                p = job["progress"]
                bar.n = min(p["fraction"], 1.0)
                bar.set_description(f"{job['state']}: {p['stage']}")
                if p["episode"]:
                    bar.set_postfix(episode=p["episode"], views=p["current_views"], best=p["best_views"])
                bar.refresh()
        if bar is not None:
            bar.close()
        return last

    def result(self, job_id: str, include_visibility: bool = False) -> dict:
        """The plan as a dict (the fields of ``viewplan plan --json``); with ``include_visibility``,
        ``result['visibility']`` holds the arrays of the .npz interchange format."""
        out, blob = None, io.BytesIO()
        try:
            for chunk in self._stub.GetResult(pb.GetResultRequest(job_id=job_id, include_visibility=include_visibility),
                                              metadata=self._metadata, timeout=max(self.timeout, 600)):
                if chunk.WhichOneof("part") == "result":
                    out = json.loads(chunk.result.plan_json)
                else:
                    blob.seek(chunk.visibility.offset)
                    blob.write(chunk.visibility.data)
        except grpc.RpcError as err:
            _raise(err)
        if include_visibility:
            blob.seek(0)
            with np.load(blob, allow_pickle=False) as z:
                out["visibility"] = {k: z[k] for k in z.files}
        return out
