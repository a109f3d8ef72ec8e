import os

import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")  # before anything imports OpenGL


@pytest.fixture(scope="module")
def mesh_file(tmp_path_factory):
    """An ASCII PLY icosphere of 1,280 faces."""
    import trimesh

    path = tmp_path_factory.mktemp("m") / "ico.ply"
    trimesh.creation.icosphere(subdivisions=3).export(path, encoding="ascii")
    return path


@pytest.fixture(scope="session")
def compiled_kernels(tmp_path_factory):
    """The numba kernels of the planners and of the surface rule compiled into numba's on-disk cache
    (or loaded from it) before a test that keeps a time limit, in this process or a server's job
    processes, so that no verdict depends on compile time: a fresh clone compiles for ~30 s."""
    import numpy as np

    from viewplan import methods, pipeline
    from viewplan.mesh import builtin
    from viewplan.pairs import pairs
    from viewplan.planners import branch, local
    from viewplan.spec import JobSpec

    from .helpers import random_instance

    inst = random_instance(0, views=11)
    stop = np.zeros(1, dtype=np.int64)
    for rcc in (1.0, 0.9):
        # every component by itself: best may prove a plan before some of them run
        plans = [methods.plan(inst, m, rcc) for m in ("greedy", "alternating", "textbook-greedy", "exact")]
        views = plans[0].views
        problem = branch.prepare(inst, stop)
        for k in range(1, len(views) + 1):
            branch.search(problem, k, rcc, float("inf"))
        local.beam(inst, rcc, 8, float("inf"))
        local.multistart(inst, rcc, float("inf"))
        local.two_for_one(inst, views, rcc, float("inf"))
        local.cover_with_fewer(inst, problem, views, rcc, float("inf"), stop)
        methods.plan(inst, "best", rcc, time_limit=600)
        tri = pairs(inst, np.random.default_rng(0).normal(size=(inst.n_views, 3)) * 3, (20.0, 70.0))
        methods.plan(inst, "best", rcc, time_limit=600, views_per_face=2, pairs=tri)
    pipeline.run(JobSpec(mesh=builtin("sphere"), cameras="sphere:6", width=32, height=24, jobs=1,
                         cache_dir=str(tmp_path_factory.mktemp("warm"))))
