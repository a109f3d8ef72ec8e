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
    from viewplan import methods, pipeline
    from viewplan.mesh import builtin
    from viewplan.spec import JobSpec

    from .helpers import random_instance

    inst = random_instance(0, views=11)
    for rcc in (1.0, 0.9):
        methods.plan(inst, "best", rcc, time_limit=600)
    pipeline.run(JobSpec(mesh=builtin("sphere"), cameras="sphere:6", width=32, height=24, jobs=1,
                         cache_dir=str(tmp_path_factory.mktemp("warm"))))
