"""Small instances with known answers, built without rendering."""

import numpy as np
import scipy.sparse as sp
import trimesh

from viewplan import coverage as cov
from viewplan import mesh as vm


def strip(n_quads: int) -> vm.Mesh:
    """A 1 x n strip of unit quads, two equal triangles each, faces ordered left to right."""
    verts = [[x, y, 0.0] for x in range(n_quads + 1) for y in (0, 1)]
    faces = []
    for q in range(n_quads):
        a, b, c, d = 2 * q, 2 * q + 2, 2 * q + 3, 2 * q + 1
        faces += [[a, b, c], [a, c, d]]
    return vm.from_arrays(verts, faces, name="strip")


def instance_from_quads(n_quads: int, views: list[list[int]]) -> cov.Instance:
    """Views given as lists of quad indices on a strip."""
    m = strip(n_quads)
    seen = np.zeros((len(views), m.n_faces), bool)
    for v, quads in enumerate(views):
        for q in quads:
            seen[v, [2 * q, 2 * q + 1]] = True
    return cov.Instance(m, sp.csr_matrix(seen))


def random_instance(seed: int, views: int = 10) -> cov.Instance:
    rng = np.random.default_rng(seed)
    m = vm.from_trimesh(trimesh.creation.icosphere(subdivisions=1))
    seen = np.zeros((views, m.n_faces), bool)
    for v in range(views):
        d = rng.normal(size=3)
        seen[v] = m.face_centers @ (d / np.linalg.norm(d)) > rng.uniform(-0.1, 0.5)
    return cov.Instance(m, sp.csr_matrix(seen))


def brute_force(instance: cov.Instance, rcc: float, k: int = 1) -> int:
    """The fewest views whose union meets the RCC with k views per face, trying every subset by size."""
    import itertools

    from viewplan.planners import coverage_of, meets

    for n in range(1, instance.n_views + 1):
        for views in itertools.combinations(range(instance.n_views), n):
            if meets(coverage_of(instance, views, k), rcc):
                return n
    raise AssertionError("no subset meets the RCC")
