"""Typed translation between protobuf messages and library types (:class:`viewplan.spec.JobSpec`)."""

from __future__ import annotations

import json
from dataclasses import dataclass

from viewplan import cameras as vc
from viewplan.errors import CameraError, InvalidInputError
from viewplan.spec import JobSpec
from viewplan_proto.v1 import viewplan_pb2 as pb

from .errors import BadRequest

STATES = {"queued": pb.JOB_STATE_QUEUED, "running": pb.JOB_STATE_RUNNING, "succeeded": pb.JOB_STATE_SUCCEEDED,
          "failed": pb.JOB_STATE_FAILED, "cancelled": pb.JOB_STATE_CANCELLED}
#: JobSpec field -> its path in CreateJobRequest, so errors name what the client sent.
PROTO_PATHS = {"width": "spec.intrinsics.width", "height": "spec.intrinsics.height",
               "yfov_deg": "spec.intrinsics.yfov_deg", "cameras": "spec.cameras", "mesh": "spec.mesh_id"}
#: Optional scalar fields copied as they are (unset: the JobSpec default).
_OPTIONAL = ("rcc", "seed", "episodes", "min_pixels", "time_limit", "max_range", "max_incidence_deg",
             "min_resolution", "tour_closed", "tour_margin", "max_flight_length", "beam_width",
             "views_per_face", "min_altitude", "gsd_mm", "metres_per_unit",
             "min_clearance", "max_waypoints", "max_altitude")
#: String fields whose empty value means the default.
_STRINGS = ("method", "visibility", "start", "protocol", "up", "ground", "camera")


def proto_path(field: str) -> str:
    if field.startswith("cameras["):  # an entry of an explicit list: cameras[3].znear
        return f"spec.cameras.list.{field}"
    return PROTO_PATHS.get(field, f"spec.{field}") if field else "spec"


def at_request_path(exc: InvalidInputError) -> InvalidInputError:
    """The same error, its field renamed to the request path the client sent."""
    return InvalidInputError(str(exc).removeprefix(f"{exc.field}: "), proto_path(exc.field))


@dataclass(frozen=True)
class StoredJob:
    """What the store keeps of a job request: the mesh it names and the library spec."""

    mesh_id: str
    spec: JobSpec

    def to_dict(self) -> dict:
        return {"mesh_id": self.mesh_id, "spec": self.spec.to_dict()}

    @classmethod
    def from_dict(cls, d: dict) -> StoredJob:
        return cls(d["mesh_id"], JobSpec.from_dict(d["spec"]))


def spec_from_proto(msg: pb.JobSpec) -> StoredJob:
    """The request's spec with defaults filled in; checks everything that needs no mesh.

    Raises
    ------
    InvalidInputError
        ``field`` is the request path (``spec.intrinsics.height``, ``spec.rcc``, ...).
    """
    if not msg.mesh_id:
        raise BadRequest("spec.mesh_id: required")
    which = msg.cameras.WhichOneof("source")
    fields: dict = {"visibility_only": msg.visibility_only, "prune": msg.prune, "tour": msg.tour}
    if msg.tour_start:
        fields["tour_start"] = tuple(msg.tour_start)
    if msg.gimbal_pitch:
        fields["gimbal_pitch"] = tuple(msg.gimbal_pitch)
    if msg.triangulation_angle:
        fields["triangulation_angle"] = tuple(msg.triangulation_angle)
    if which == "generator":  # never a file name: a client's camera file comes as a list
        try:
            vc.parse_generator(msg.cameras.generator)
        except CameraError as exc:
            raise CameraError(f"{str(exc).removeprefix('cameras: ')}; send camera files as spec.cameras.list",
                              "spec.cameras.generator") from None
        fields["cameras"] = msg.cameras.generator
    elif which == "list":
        if not msg.cameras.list.cameras:
            raise CameraError("the camera list is empty", "spec.cameras")
        fields["cameras"] = {"cameras": [_camera_dict(c) for c in msg.cameras.list.cameras]}
    for name in ("width", "height", "yfov_deg"):
        if msg.intrinsics.HasField(name):
            fields[name] = getattr(msg.intrinsics, name)
    for name in _OPTIONAL:
        if msg.HasField(name):
            fields[name] = getattr(msg, name)
    for name in _STRINGS:
        if getattr(msg, name):
            fields[name] = getattr(msg, name)
    try:
        spec = JobSpec(**fields)
    except InvalidInputError as exc:
        raise at_request_path(exc) from None
    return StoredJob(msg.mesh_id, spec)


def _camera_dict(c: pb.Camera) -> dict:
    d = {"position": list(c.position)}
    if c.look_at:
        d["look_at"] = list(c.look_at)
    else:
        d["forward"] = list(c.forward)
    if c.up:
        d["up"] = list(c.up)
    for key in ("yfov_deg", "znear", "zfar"):
        if c.HasField(key):
            d[key] = getattr(c, key)
    return d


def spec_to_proto(job: StoredJob) -> pb.JobSpec:
    spec = job.spec
    cams = spec.cameras
    camera_spec = pb.CameraSpec(generator=cams) if isinstance(cams, str) else pb.CameraSpec(
        list=pb.CameraList(cameras=[pb.Camera(**c) for c in cams["cameras"]]))
    out = pb.JobSpec(mesh_id=job.mesh_id, cameras=camera_spec,
                     intrinsics=pb.Intrinsics(width=spec.width, height=spec.height, yfov_deg=spec.yfov_deg),
                     visibility_only=spec.visibility_only, prune=spec.prune, tour=spec.tour,
                     tour_start=spec.tour_start or (), gimbal_pitch=spec.gimbal_pitch or (),
                     triangulation_angle=spec.triangulation_angle or (),
                     **{name: _text(getattr(spec, name)) for name in _STRINGS})
    for name in _OPTIONAL:
        if getattr(spec, name) is not None:
            setattr(out, name, getattr(spec, name))
    return out


def _text(value) -> str:
    """A string field of the proto: '' for unset, numbers (a ground height) as their repr."""
    return "" if value is None else value if isinstance(value, str) else repr(float(value))


def replies(job: StoredJob) -> tuple[bytes, bytes, int]:
    """What the store keeps to answer for a job without parsing its spec again: the reply's spec
    in full, the same without an explicit camera list (which can be megabytes), and the list's length."""
    spec = spec_to_proto(job)
    n_cameras = len(spec.cameras.list.cameras) if spec.cameras.WhichOneof("source") == "list" else 0
    full = spec.SerializeToString()
    if n_cameras:
        spec.cameras.list.Clear()
    return full, spec.SerializeToString(), n_cameras


def job_to_proto(job: dict) -> pb.Job:
    """A job row of the store (:meth:`viewplan_server.store.Store.reply_row`), its ``spec_pb`` the full
    spec or the summary."""
    p = job["progress"]
    return pb.Job(job_id=job["id"], state=STATES[job["state"]], spec=pb.JobSpec.FromString(job["spec_pb"]),
                  n_cameras=job["n_cameras"],
                  progress=pb.Progress(stage=p.get("stage", ""), fraction=p.get("fraction", 0.0),
                                       episode=p.get("episode", 0), current_views=p.get("current_views", 0),
                                       best_views=p.get("best_views", 0)),
                  error=job["error"], created_at=job["created"], updated_at=job["updated"], attempts=job["attempts"])


def result_to_proto(result: dict) -> pb.Result:
    return pb.Result(method=result.get("method", ""), views=result.get("views", []),
                     lambdas=result.get("lambdas") or [], coverage=result.get("coverage", 0.0),
                     rcc=result.get("rcc", 0.0), n_views=result.get("n_views", 0),
                     n_candidates=result.get("n_candidates", 0), seconds=result.get("seconds", 0.0),
                     view_face_counts=result.get("view_face_counts", []), plan_json=json.dumps(result),
                     visibility_only=result.get("visibility_only", False), order=result.get("order", []),
                     tour_length=result.get("tour_length", 0.0),
                     flights=[pb.Flight(views=f["views"], length=f["length"]) for f in result.get("flights", [])],
                     source=result.get("source") or "", episodes=result.get("episodes") or 0,
                     ms_per_episode=result.get("ms_per_episode") or 0.0,
                     **{k: result[k] for k in ("lower_bound", "optimal") if result.get(k) is not None})


def mesh_to_proto(m: dict) -> pb.MeshInfo:
    return pb.MeshInfo(mesh_id=m["id"], filename=m["filename"], size=m["size"], faces=m["faces"],
                       vertices=m["vertices"], created_at=m["created"])


#: Page sizes of the list RPCs: the default when 0, and the most per reply (about 1 KB each).
PAGE_SIZE, MAX_PAGE_SIZE = 50, 500


def page_size(n: int) -> int:
    if n > MAX_PAGE_SIZE:
        raise BadRequest(f"page_size: at most {MAX_PAGE_SIZE}, got {n}")
    return n or PAGE_SIZE


def page_token(row: dict) -> str:
    """An opaque token for the page after ``row``: its (created, id), hex-encoded."""
    return json.dumps([row["created"], row["id"]]).encode().hex()


def after_token(token: str) -> tuple | None:
    if not token:
        return None
    if len(token) > 512:  # a token this server gives is about 100 characters
        raise BadRequest("page_token: not a token this server gave")
    try:
        created, key = json.loads(bytes.fromhex(token))
        return float(created), str(key)
    except (ValueError, TypeError):
        raise BadRequest("page_token: not a token this server gave") from None

