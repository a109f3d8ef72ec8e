"""viewplan: rendering-based view planning (Kaba, Uzunbas & Lim, CVPR 2017) and beyond.

``viewplan.run(JobSpec(...)) -> Result`` runs one job (docs/architecture.md); ``viewplan.plan(source,
method, rcc, **spec_fields) -> Plan`` is the one-call shortcut. The layers underneath are plain
modules: mesh, cameras, render, visibility, coverage, planners, rl, methods, pipeline.
"""

from __future__ import annotations

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")  # before anything imports OpenGL

__version__ = "0.1.0"

__all__ = ["JobSpec", "plan", "run"]


def __getattr__(name):
    # lazy, so ``import viewplan`` (and ``viewplan --help``) stays light
    if name == "JobSpec":
        from .spec import JobSpec

        return JobSpec
    if name == "run":
        from .pipeline import run

        return run
    raise AttributeError(f"module 'viewplan' has no attribute {name!r}")


def plan(source, method: str = "greedy", rcc: float = 1.0, **fields):
    """Plan views for a mesh path, a :class:`~viewplan.mesh.Mesh` or a visibility ``.npz`` path.

    ``fields`` are any other :class:`~viewplan.spec.JobSpec` fields (``cameras``, ``width``,
    ``visibility``, ``time_limit``, ``episodes``, ...); visibility is computed and cached on disk.
    """
    from .pipeline import run
    from .spec import JobSpec

    return run(JobSpec(mesh=source, method=method, rcc=rcc, **fields)).plan
