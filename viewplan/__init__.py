"""viewplan: rendering-based view planning (Kaba, Uzunbas & Lim, CVPR 2017) and beyond.

The public API (``docs/api.md`` has a worked example):

- :func:`plan` ``(source, method, rcc, **fields) -> Plan``: the one-call shortcut.
- :func:`run` ``(JobSpec) -> Result``: one job with progress and cancellation.
- :class:`JobSpec`: every option of a job, its unit and default (``help(viewplan.JobSpec)``).
- :func:`draw` ``(result, path) -> Path``: a picture of the plan's coverage.
- :func:`export` ``(result, fmt, out) -> [Path]``: the plan's waypoints as CSV, JSON, KML, MAVLink, glTF.
- The exceptions: :class:`ViewplanError` and below it :class:`InvalidInputError` (naming the field),
  :class:`MeshError`, :class:`CameraError`, :class:`ModelFileError`, :class:`RenderError`, :class:`Cancelled`.

The layers underneath are plain modules: mesh, cameras, render, visibility, coverage, planners, rl,
methods, pipeline, tour, waypoints (docs/architecture.md). ``import viewplan`` stays light: the
renderer, numba and scipy load when a job first needs them.
"""

from __future__ import annotations

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")  # before anything imports OpenGL

from .errors import (  # noqa: E402
    CameraError,
    Cancelled,
    InvalidInputError,
    MeshError,
    ModelFileError,
    RenderError,
    ViewplanError,
)
from .spec import JobSpec  # noqa: E402

__version__ = "0.1.0"

__all__ = ["plan", "run", "draw", "export", "JobSpec", "Result", "ViewplanError", "InvalidInputError", "MeshError",
           "CameraError", "ModelFileError", "RenderError", "Cancelled"]


def __getattr__(name):
    # lazy, so that ``import viewplan`` (and ``viewplan --help``) does not load the pipeline
    if name == "Result":
        from .pipeline import Result

        return Result
    raise AttributeError(f"module 'viewplan' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | {"Result"})


def run(spec: JobSpec, progress=None, cancel=None):
    """Run one job: visibility (rendered and cached on disk), then the plan unless
    ``spec.visibility_only``; returns a :class:`viewplan.pipeline.Result` (``.plan``, ``.visibility``,
    ``.tour``, ``.to_dict()``).

    ``progress(event)`` receives progress dicts; ``cancel()`` is polled with each and returning True
    raises :class:`Cancelled` (:func:`viewplan.pipeline.run`).
    """
    from .pipeline import run as run_job

    return run_job(spec, progress, cancel)


def plan(source, method: str = "greedy", rcc: float = 1.0, **fields):
    """Plan views for a mesh path, a :class:`~viewplan.mesh.Mesh` or a visibility ``.npz`` path.

    ``fields`` are any other :class:`JobSpec` fields (``cameras``, ``width``, ``visibility``,
    ``time_limit``, ``episodes``, ...); visibility is computed and cached on disk. Returns the
    :class:`~viewplan.planners.record.Plan`.
    """
    return run(JobSpec(mesh=source, method=method, rcc=rcc, **fields)).plan


def draw(result, path, **options):
    """Write a picture (PNG) of ``result``'s plan: every face coloured by the first selected view
    that covers it (grey: not covered), the selected cameras drawn in the same colours, a caption.
    Returns the path. ``options`` go to :func:`viewplan.report.pictures.render_faces` (``size``, ...).
    """
    from .report.pictures import coverage_render

    vis = result.visibility
    if result.tour is not None:
        options.setdefault("tour", result.tour.to_dict())
    return coverage_render(vis.mesh, vis.seen(), vis.cameras, result.plan.views, path, **options)


def export(result, fmt: str, out, axes: str | None = None, origin=None, unit_m: float = 1.0):
    """Write the plan's waypoints as ``fmt`` (:data:`viewplan.waypoints.FORMATS`) to ``out``; returns the
    files written. ``result`` is a :class:`~viewplan.pipeline.Result` or its ``to_dict()`` (a plan JSON).
    ``axes`` (unset: from the plan's scene up), ``origin`` (lat,lon,alt) and ``unit_m`` (metres per
    mesh unit) place it on Earth (:func:`viewplan.waypoints.write`, docs/flights.md).
    """
    from . import waypoints

    mesh = result.visibility.mesh if hasattr(result, "visibility") else None
    record = result.to_dict() if hasattr(result, "to_dict") else result
    return waypoints.write(record, fmt, out, axes=axes, origin=origin, unit_m=unit_m, mesh=mesh)
