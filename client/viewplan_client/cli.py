"""``viewplan-client``: plan, status, result, export, list, cancel, health against a running server."""

from __future__ import annotations

import argparse
import json
import os
import sys

from viewplan import waypoints  # waypoint files: numpy and the standard library, not the planner
from viewplan.errors import InvalidInputError

from .api import Client, ClientError

PLAN_FIELDS = ("method", "views", "lambdas", "coverage", "rcc", "n_views", "n_candidates", "seconds", "optimal",
               "lower_bound", "lp_bound", "source", "episodes", "ms_per_episode", "trace", "params", "mesh_hash",
               "camera_hash", "view_face_counts", "order", "tour_length", "tour_closed", "tour_start", "flights",
               "gap", "found_by", "history")


def _numbers(text: str) -> list[float]:
    """``x,y,z`` -> floats; the server checks how many and their range."""
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by commas, got {text!r}") from None


#: Job options: flag -> (create_job keyword, type). Unset flags send nothing: the server's defaults apply.
JOB_OPTIONS = {"--method": ("method", str), "--cameras": ("cameras", str), "--width": ("width", int),
               "--height": ("height", int), "--yfov": ("yfov_deg", float), "--rcc": ("rcc", float),
               "--episodes": ("episodes", int), "--seed": ("seed", int), "--time-limit": ("time_limit", float),
               "--min-pixels": ("min_pixels", int), "--visibility": ("visibility", str),
               "--max-range": ("max_range", float), "--max-incidence": ("max_incidence_deg", float),
               "--min-resolution": ("min_resolution", float), "--start": ("start", str),
               "--protocol": ("protocol", str), "--tour-start": ("tour_start", _numbers),
               "--tour-margin": ("tour_margin", float), "--max-flight-length": ("max_flight_length", float),
               "--beam-width": ("beam_width", int), "--views-per-face": ("views_per_face", int),
               "--triangulation-angle": ("triangulation_angle", _numbers),
               "--up": ("up", str), "--ground": ("ground", str), "--min-altitude": ("min_altitude", float),
               "--gimbal-pitch": ("gimbal_pitch", _numbers), "--min-clearance": ("min_clearance", float),
               "--camera": ("camera", str), "--gsd": ("gsd_mm", float), "--unit": ("metres_per_unit", float),
               "--max-waypoints": ("max_waypoints", int), "--max-altitude": ("max_altitude", float)}


def camera_option(value: str | None):
    """A generator spec goes as it is; a local camera JSON file is read here and sent as a list
    (the server never opens a file a client names)."""
    if value is not None and (value.lower().rstrip("/.").endswith(".json") or os.path.isfile(value)):
        try:
            with open(value) as f:
                return json.load(f)
        except (OSError, ValueError) as exc:
            raise ClientError("INVALID_ARGUMENT", f"cameras: cannot read {value}: {exc}") from None
    return value


def cmd_plan(c: Client, args) -> dict:
    mesh_id = c.upload_mesh(args.mesh)
    options = {key: getattr(args, key) for key, _ in JOB_OPTIONS.values()}
    options["cameras"] = camera_option(options["cameras"])
    job_id = c.create_job(mesh_id, prune=args.prune, tour=args.tour, tour_closed=args.tour_closed, **options)
    if not args.wait:
        return {"job_id": job_id}
    job = c.wait(job_id, progress=not args.json)
    if job["state"] != "succeeded":
        raise ClientError("FAILED_PRECONDITION", f"job {job_id} {job['state']}: {job.get('error', '')}")
    result = c.result(job_id)
    out = {k: result[k] for k in PLAN_FIELDS if k in result}
    out["job_id"] = job_id
    return out


def cmd_export(c: Client, args) -> dict:
    plan = c.result(args.job)
    try:
        files = waypoints.write_with_options(plan, args)
    except InvalidInputError as exc:
        raise ClientError("INVALID_ARGUMENT", str(exc)) from None
    return {"job_id": args.job, "files": [str(f) for f in files]}


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="viewplan-client", description="Client for the viewplan gRPC service")
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--address", default="127.0.0.1:50051")
    common.add_argument("--token", default=None, help="bearer token (visible to local users in ps: prefer "
                        "--token-file or VIEWPLAN_TOKEN)")
    common.add_argument("--token-file", default=None, metavar="PATH", help="read the token from this file")
    common.add_argument("--json", action="store_true")
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("plan", parents=[common], help="upload a mesh and plan views")
    p.add_argument("mesh")
    for name, (key, kind) in JOB_OPTIONS.items():
        p.add_argument(name, dest=key, type=kind, default=None,
                       help="unset: the server's default (proto/viewplan/v1/viewplan.proto)")
    p.add_argument("--prune", action="store_true")
    p.add_argument("--tour", action="store_true", help="order the views into a tour (docs/flights.md)")
    p.add_argument("--tour-closed", dest="tour_closed", action="store_true", default=None)
    p.add_argument("--tour-open", dest="tour_closed", action="store_false")
    p.add_argument("--wait", action="store_true", help="wait for the plan and print it")
    for name in ("status", "result", "cancel"):
        q = sub.add_parser(name, parents=[common])
        q.add_argument("job")
    sub.add_parser("list", parents=[common])
    q = sub.add_parser("export", parents=[common], help="write a finished job's waypoints to a file")
    q.add_argument("job")
    for flag, options in waypoints.OPTIONS.items():
        q.add_argument(flag, **options)
    sub.add_parser("health", parents=[common])
    return parser


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        token = args.token
        if args.token_file:
            try:
                with open(args.token_file) as f:
                    token = f.readline().strip()
            except OSError as exc:
                raise ClientError("INVALID_ARGUMENT", f"--token-file: {exc.strerror}") from None
        with Client(args.address, token or os.environ.get("VIEWPLAN_TOKEN") or None) as c:
            if args.command == "plan":
                out = cmd_plan(c, args)
            elif args.command == "status":
                out = c.status(args.job)
            elif args.command == "result":
                out = c.result(args.job)
            elif args.command == "cancel":
                out = c.cancel(args.job)
            elif args.command == "export":
                out = cmd_export(c, args)
            elif args.command == "list":
                out = c.list_jobs()
            else:
                out = {"status": c.health()}
    except ClientError as exc:
        print(f"viewplan-client: {exc.code}: {exc.details}", file=sys.stderr)
        return 1
    if args.json or args.command in ("plan", "result", "list", "export"):
        print(json.dumps(out))
    elif args.command == "health":
        print(out["status"])
        return 0 if out["status"] == "SERVING" else 1
    else:
        print(f"{out['job_id']}: {out['state']} ({out['progress']['stage']} {out['progress']['fraction']:.0%})"
              + (f" error: {out['error']}" if "error" in out else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
