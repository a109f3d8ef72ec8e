import os

import pytest

os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")  # before anything imports OpenGL


@pytest.fixture(scope="session")
def compiled_kernels():
    """The planners' numba kernels compiled (or loaded from numba's cache) before a test that keeps a
    time limit, so that no verdict depends on compile time: a fresh clone compiles for ~30 s."""
    from viewplan import methods

    from .helpers import random_instance

    inst = random_instance(0, views=11)
    for rcc in (1.0, 0.9):
        methods.plan(inst, "best", rcc, time_limit=600)
