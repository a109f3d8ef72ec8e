"""The one pipeline: ``run(spec) -> Result``; mesh -> cameras -> visibility -> instance -> plan.

Every entry point (the Python API, ``viewplan plan | visibility | train``, the report, the
benchmarks, the server's worker) builds a :class:`~viewplan.spec.JobSpec` and calls :func:`run`
or one of the steps below it, so a new option is read in exactly one place.
"""

from __future__ import annotations

import weakref
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import cameras as vc
from . import mesh as vm
from . import scene
from . import visibility as vv
from .coverage import Instance
from .errors import Cancelled, InvalidInputError
from .optics import parse_camera
from .planners.record import Plan
from .spec import JobSpec
from .tour import Sphere, Tour, plan_tour

#: ``progress(event)`` receives dicts: ``{"stage": "visibility", "done": i, "total": n}`` and
#: ``{"stage": "planning", "episode": k, "total": episodes, "current_views": v, "best_views": b}``.
Progress = Callable[[dict], None]


@dataclass(eq=False)
class Result:
    """What a job produced, with the provenance a user needs to trust and reproduce it."""

    spec: JobSpec
    visibility: vv.Visibility
    plan: Plan | None = None
    agent: object | None = None  # the trained agent, when the method learns
    tour: Tour | None = None  # when the spec asks for a tour
    #: The scene frame and the candidates it dropped (:func:`candidates`); None for a loaded matrix.
    scene: dict | None = None

    @property
    def instance(self) -> Instance:
        return instance_of(self.visibility)

    @property
    def provenance(self) -> dict:
        v = self.visibility
        return {"mesh_hash": v.mesh.hash, "camera_hash": v.cameras.hash,
                "visibility_key": vv.cache_key(v.mesh, v.cameras, v.settings), "visibility": v.settings.mode}

    def to_dict(self) -> dict:
        """The plan's fields (``viewplan plan --json``) plus provenance and per-view face counts."""
        counts = self.visibility.faces_per_view()
        if self.plan is None:
            inst = self.instance
            return {"visibility_only": True, "method": "", "views": [], "n_views": 0,
                    "n_candidates": self.visibility.n_views, "coverage": 0.0, "rcc": self.spec.rcc,
                    "coverable_faces": int(inst.coverable.sum()), "view_face_counts": counts.tolist(),
                    **self.provenance, **({"scene": self.scene} if self.scene else {})}
        center, radius = self.visibility.mesh.bounding_sphere
        d = {**self.plan.to_dict(), **self.provenance, "view_face_counts": counts[self.plan.views].tolist(),
             "view_poses": view_poses(self.visibility.cameras, self.plan.views),
             "object": {"center": center.tolist(), "radius": radius},
             "image": {"width": self.visibility.cameras.width, "height": self.visibility.cameras.height},
             "metres_per_unit": self.spec.metres_per_unit}
        if self.tour is not None:
            d.update(self.tour.to_dict())
        if self.scene is not None:
            d["scene"] = self.scene
        if self.spec.camera is not None:
            d["camera"] = {**parse_camera(self.spec.camera).to_dict(), "gsd_mm": self.spec.gsd_mm,
                           "metres_per_unit": self.spec.metres_per_unit,
                           "render": [self.spec.width, self.spec.height]}
        return d


_INSTANCES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def instance_of(vis: vv.Visibility) -> Instance:
    """The planning instance of a visibility matrix, built once per matrix: its derived arrays (edge
    incidence, masks) cost seconds on large meshes, and the report plans one matrix many times."""
    inst = _INSTANCES.get(vis)
    if inst is None:
        inst = _INSTANCES[vis] = Instance(vis.mesh, vis.seen())
    return inst


def view_poses(cams: vc.Cameras, views) -> list[dict]:
    """Pose of each view: position, forward and up (mesh frame), vertical field of view."""
    return [{"view": int(v), "position": cams.position[v].tolist(), "forward": cams.forward[v].tolist(),
             "up": cams.up[v].tolist(), "yfov_deg": float(np.degrees(cams.yfov[v]))} for v in views]


def tour(spec: JobSpec, vis: vv.Visibility, plan: Plan) -> Tour:
    """The plan's views in flying order (and flights), with the spec's tour options.

    An object in free space (no ground, no ``min_clearance``) is flown around its safety sphere. In a
    scene (a ground or a clearance) legs are planned collision-free (:mod:`viewplan.motion`): at least
    ``min_clearance`` from the surface (``min_altitude`` where it is unset), above the ground plus
    ``min_altitude``; each leg records its exact least distance to the surface (``clearance``).

    Raises
    ------
    FlightError
        A leg that cannot be flown within the scene's limits (the CLI exits 2, a job fails with
        FAILED_PRECONDITION).
    """
    frame = scene_frame(spec, vis.mesh)
    if frame.floor is None and spec.min_clearance is None:
        center, radius = vis.mesh.bounding_sphere
        space = Sphere(center, max(0.0, radius + spec.tour_margin))
        return plan_tour(plan.views, vis.cameras.position, space, spec.tour_start, spec.tour_closed,
                         spec.max_flight_length, spec.max_waypoints)
    from .motion import FlightLegs, Scene, flown, least_clearance

    clearance = spec.min_clearance if spec.min_clearance is not None else frame.min_altitude
    if not clearance > 0:
        raise InvalidInputError("a tour over a ground needs a distance to keep from the object: set min_clearance "
                                "(or a positive min_altitude)", "min_clearance")
    ceiling = None if spec.max_altitude is None else frame.ground + spec.max_altitude
    flight = Scene(vis.mesh, float(clearance), tuple(float(x) for x in frame.vector), frame.floor, ceiling)
    legs = FlightLegs(flight)
    out = plan_tour(plan.views, vis.cameras.position, legs, spec.tour_start, spec.tour_closed,
                    spec.max_flight_length, spec.max_waypoints)
    for leg in out.legs:
        leg["clearance"] = least_clearance(flight, flown(leg, legs.climbs))
    return out


def _checker(progress: Progress | None, cancel: Callable[[], bool] | None):
    def emit(event: dict) -> None:
        if cancel is not None and cancel():
            raise Cancelled("cancelled by request")
        if progress is not None:
            progress(event)
    return emit


def load_mesh(spec: JobSpec) -> vm.Mesh:
    if isinstance(spec.mesh, vm.Mesh):
        return spec.mesh
    if spec.mesh is None:
        raise InvalidInputError("a mesh is required", "mesh")
    return vm.load(spec.mesh)


def scene_frame(spec: JobSpec, mesh: vm.Mesh) -> scene.Frame:
    """The spec's scene frame on ``mesh``; ``up=auto`` reads the convention of the mesh's file."""
    source = spec.mesh if isinstance(spec.mesh, (str, Path)) else mesh.source or None
    return scene.frame(mesh, spec.up, spec.ground, spec.min_altitude, spec.gimbal_pitch, source, spec.min_clearance)


def cameras_for(spec: JobSpec, mesh: vm.Mesh, frame: scene.Frame | None = None) -> vc.Cameras:
    """The spec's candidate cameras: a generator (about ``frame``'s up axis, above its floor), a JSON
    file or document, or given cameras."""
    cams = spec.cameras
    if isinstance(cams, vc.Cameras):
        return cams
    if isinstance(cams, dict):
        return vc.from_document(cams, spec.width, spec.height, spec.yfov_deg)
    if frame is None:
        return vc.generate(str(cams), mesh, spec.width, spec.height, spec.yfov_deg)
    return vc.generate(str(cams), mesh, spec.width, spec.height, spec.yfov_deg, frame.vector, frame.floor)


def candidates(spec: JobSpec, mesh: vm.Mesh) -> tuple[vc.Cameras, dict]:
    """The candidates a job renders: :func:`cameras_for` less those that break the scene frame, and
    the frame with the count dropped for each reason (the plan's ``scene``)."""
    frame = scene_frame(spec, mesh)
    cams, dropped = scene.constrain(cameras_for(spec, mesh, frame), frame, mesh)
    return cams, {**frame.to_dict(), "dropped": dropped}


def visibility(spec: JobSpec, progress: Progress | None = None, cancel: Callable[[], bool] | None = None,
               executor=None, notes: dict | None = None) -> vv.Visibility:
    """The spec's visibility matrix: read from a ``.npz``, or rendered (and cached on disk); with an
    ``executor`` (:func:`viewplan.visibility.compute`) the cameras are rendered in shards elsewhere.
    ``notes`` (a dict) receives the ``scene`` of :func:`candidates` when the cameras are rendered."""
    emit = _checker(progress, cancel)
    if isinstance(spec.mesh, (str, Path)) and Path(spec.mesh).suffix.lower() == ".npz":
        return vv.load(spec.mesh)
    mesh = load_mesh(spec)
    cams, frame = candidates(spec, mesh)
    if notes is not None:
        notes["scene"] = frame
    emit({"stage": "visibility", "done": 0, "total": len(cams)})
    cache = Path(spec.cache_dir) if spec.cache_dir else None
    return vv.cached(mesh, cams, spec.settings(), cache, jobs=spec.jobs, executor=executor,
                     progress=lambda done, total: emit({"stage": "visibility", "done": done, "total": total}))


def agent_options(spec: JobSpec, emit: Progress, keep: dict, total: int) -> dict:
    """Options of :func:`viewplan.rl.planning.plan_with_agent` for the spec's agent, whose
    per-episode callback emits progress towards ``total`` episodes and keeps the agent."""

    def callback(agent):
        keep["agent"] = agent
        if agent.episodes_done % 10 == 0 or agent.episodes_done == total:
            emit({"stage": "planning", "episode": agent.episodes_done, "total": total,
                  "current_views": agent.history[-1], "best_views": len(agent.best_views or ())})

    return {"episodes": spec.episodes, "seed": spec.seed, "model": spec.model, "start": spec.start,
            "protocol": spec.protocol, "callback": callback}


def plan(spec: JobSpec, vis: vv.Visibility, progress: Progress | None = None,
         cancel: Callable[[], bool] | None = None, checkpoint=None) -> Result:
    """Plan on a computed visibility with the spec's method and options; agents resume from and
    save to ``checkpoint`` (a path) when given."""
    from . import methods

    emit = _checker(progress, cancel)
    inst = instance_of(vis)
    method, _ = spec.plan_method()
    keep: dict = {}
    total, options = 0, {}
    if method.kind == "agent":
        from .rl.agent import Config

        total = spec.episodes if spec.episodes is not None else Config.episodes
        options = agent_options(spec, emit, keep, total)
        if checkpoint is not None:
            options["checkpoint"] = checkpoint
    emit({"stage": "planning", "episode": 0, "total": total, "current_views": 0, "best_views": 0})
    progress_of_best = emit if method.kind == "best" else None
    pairs = None
    if spec.triangulation_angle is not None:
        from .pairs import pairs as triangulation

        pairs = triangulation(inst, vis.cameras.position, spec.triangulation_angle)
    p = methods.run(inst, method, spec.method, spec.rcc, spec.time_limit, spec.prune, spec.beam_width,
                    progress_of_best, spec.views_per_face, pairs, **options)
    p.mesh_hash, p.camera_hash = vis.mesh.hash, vis.cameras.hash
    return Result(spec, vis, p, keep.get("agent"), tour(spec, vis, p) if spec.wants_tour else None)


def run(spec: JobSpec, progress: Progress | None = None, cancel: Callable[[], bool] | None = None,
        checkpoint=None) -> Result:
    """Run one job: visibility (cached), then the plan unless ``spec.visibility_only``.

    Parameters
    ----------
    progress : callable(dict), optional
        Receives progress events (see :data:`Progress`).
    cancel : callable() -> bool, optional
        Polled with every event; returning True raises :class:`viewplan.errors.Cancelled`.
    """
    notes: dict = {}
    vis = visibility(spec, progress, cancel, notes=notes)
    if spec.visibility_only:
        return Result(spec, vis, scene=notes.get("scene"))
    result = plan(spec, vis, progress, cancel, checkpoint)
    result.scene = notes.get("scene")
    if spec.plots and result.agent is not None:
        from .rl.plots import write_plots

        write_plots(result.agent, result.plan.params["policy_plan"], Path(spec.plots))
    return result


def coverage_summary(vis: vv.Visibility) -> dict:
    """Numbers a user wants after a visibility run."""
    inst = instance_of(vis)
    per_view = vis.faces_per_view()
    return {"faces": vis.mesh.n_faces, "views": vis.n_views, "faces_per_view": float(np.mean(per_view)),
            "coverable_faces": int(inst.coverable.sum()),
            "coverable_area_fraction": float(inst.coverable_area / vis.mesh.face_areas.sum())}
