"""viewplan: rendering-based view planning (Kaba, Uzunbas & Lim, CVPR 2017) and beyond.

``viewplan.plan(source, method="greedy", rcc=1.0, ...)`` is the one-call entry point; the layers
underneath are plain modules: mesh, cameras, render, visibility, coverage, planners, rl.
"""

from __future__ import annotations

import os

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")  # before anything imports OpenGL

__version__ = "0.1.0"


def plan(source, method: str = "greedy", rcc: float = 1.0, cameras: str = "sphere:100", width: int = 640,
         height: int = 480, yfov_deg: float = 60.0, min_pixels: int = 1, **options):
    """Plan views for a mesh path, a :class:`~viewplan.mesh.Mesh`, a visibility ``.npz`` path, a
    :class:`~viewplan.visibility.Visibility` or a :class:`~viewplan.coverage.Instance`.

    Visibility is computed (and cached on disk) when needed; ``options`` go to
    :func:`viewplan.planners.plan` (``time_limit``, ``prune_views``, ``episodes``, ``seed``, ...).
    """
    from pathlib import Path

    from . import cameras as vc
    from . import mesh as vm
    from . import planners
    from . import visibility as vv
    from .coverage import Instance

    if isinstance(source, (str, Path)):
        source = vv.load(source) if Path(source).suffix.lower() == ".npz" else vm.load(source)
    if isinstance(source, vm.Mesh):
        cams = vc.generate(cameras, source, width, height, yfov_deg)
        source = vv.cached(source, cams, vv.Settings(min_pixels))
    hashes = {}
    if isinstance(source, vv.Visibility):
        hashes = {"mesh_hash": source.mesh.hash, "camera_hash": source.cameras.hash}
        source = Instance(source.mesh, source.seen())
    result = planners.plan(source, method, rcc, **options)
    for key, value in hashes.items():
        setattr(result, key, value)
    return result
