"""Translation between protobuf messages and library types / stored job records."""

from __future__ import annotations

import json

from viewplan import cameras as vc
from viewplan import planners
from viewplan.errors import CameraError, InvalidInputError
from viewplan.mesh import Mesh
from viewplan_client.v1 import viewplan_pb2 as pb

from .errors import BadRequest

STATES = {"queued": pb.JOB_STATE_QUEUED, "running": pb.JOB_STATE_RUNNING, "succeeded": pb.JOB_STATE_SUCCEEDED,
          "failed": pb.JOB_STATE_FAILED, "cancelled": pb.JOB_STATE_CANCELLED}


def spec_from_proto(spec: pb.JobSpec) -> dict:
    """A JSON-able job spec with defaults filled in; checks what needs no mesh."""
    if not spec.mesh_id:
        raise BadRequest("spec.mesh_id: required")
    which = spec.cameras.WhichOneof("source")
    if which is None:
        cameras = {"generator": "sphere:100"}
    elif which == "generator":
        cameras = {"generator": spec.cameras.generator}
    else:
        cameras = {"list": [_camera_dict(c) for c in spec.cameras.list.cameras]}
        if not cameras["list"]:
            raise CameraError("the camera list is empty", "spec.cameras")
    intr = spec.intrinsics
    out = {
        "mesh_id": spec.mesh_id,
        "cameras": cameras,
        "width": intr.width if intr.HasField("width") else vc.DEFAULT_WIDTH,
        "height": intr.height if intr.HasField("height") else vc.DEFAULT_HEIGHT,
        "yfov_deg": intr.yfov_deg if intr.HasField("yfov_deg") else vc.DEFAULT_YFOV_DEG,
        "visibility_only": spec.visibility_only,
        "method": spec.method or "greedy",
        "rcc": spec.rcc if spec.HasField("rcc") else 1.0,
        "seed": spec.seed if spec.HasField("seed") else 0,
        "episodes": spec.episodes if spec.HasField("episodes") else None,
        "min_pixels": spec.min_pixels if spec.HasField("min_pixels") else 1,
        "time_limit": spec.time_limit if spec.HasField("time_limit") else 60.0,
        "prune": spec.prune,
    }
    if not out["visibility_only"]:
        planners.parse_method(out["method"])
        out["rcc"] = planners.check_rcc(out["rcc"])
    if not out["time_limit"] > 0:
        raise InvalidInputError(f"must be positive, got {out['time_limit']}", "spec.time_limit")
    if out["min_pixels"] < 1:
        raise InvalidInputError("must be >= 1", "spec.min_pixels")
    return out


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


def spec_to_proto(spec: dict) -> pb.JobSpec:
    cams = spec["cameras"]
    camera_spec = pb.CameraSpec(generator=cams["generator"]) if "generator" in cams else pb.CameraSpec(
        list=pb.CameraList(cameras=[pb.Camera(**c) for c in cams["list"]]))
    out = pb.JobSpec(mesh_id=spec["mesh_id"], cameras=camera_spec,
                     intrinsics=pb.Intrinsics(width=spec["width"], height=spec["height"], yfov_deg=spec["yfov_deg"]),
                     visibility_only=spec["visibility_only"], method=spec["method"], rcc=spec["rcc"], seed=spec["seed"],
                     min_pixels=spec["min_pixels"], time_limit=spec["time_limit"], prune=spec["prune"])
    if spec["episodes"] is not None:
        out.episodes = spec["episodes"]
    return out


def build_cameras(spec: dict, mesh: Mesh) -> vc.Cameras:
    cams = spec["cameras"]
    if "generator" in cams:
        if cams["generator"].lower().endswith(".json"):
            raise CameraError("server-side camera files are not allowed; send an explicit list", "spec.cameras")
        return vc.generate(cams["generator"], mesh, spec["width"], spec["height"], spec["yfov_deg"])
    return vc.from_dict({"width": spec["width"], "height": spec["height"], "yfov_deg": spec["yfov_deg"],
                         "cameras": cams["list"]})


def job_to_proto(job: dict) -> pb.Job:
    p = job["progress"]
    return pb.Job(job_id=job["id"], state=STATES[job["state"]], spec=spec_to_proto(job["spec"]),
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
                     visibility_only=result.get("visibility_only", False))
