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
def compiled_kernels():
    """The planners' numba kernels compiled (or loaded from numba's cache) before a test that keeps a
    time limit, so that no verdict depends on compile time: a fresh clone compiles for ~30 s."""
    from viewplan import methods

    from .helpers import random_instance

    inst = random_instance(0, views=11)
    for rcc in (1.0, 0.9):
        methods.plan(inst, "best", rcc, time_limit=600)
