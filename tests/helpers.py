"""Small instances with known answers, built without rendering."""

import numpy as np
import scipy.sparse as sp
import trimesh

from viewplan import coverage as cov
from viewplan import mesh as vm


def strip(n_quads: int, widths=None) -> vm.Mesh:
    """A 1-high strip of quads (unit width, or ``widths``), two triangles each, faces ordered left to right."""
    x = np.concatenate([[0.0], np.cumsum(np.ones(n_quads) if widths is None else widths)])
    verts = np.stack([np.repeat(x, 2), np.tile([0.0, 1.0], n_quads + 1), np.zeros(2 * (n_quads + 1))], axis=1)
    a = 2 * np.arange(n_quads)
    faces = np.stack([np.stack([a, a + 2, a + 3], axis=1), np.stack([a, a + 3, a + 1], axis=1)], axis=1)
    return vm.from_arrays(verts, faces.reshape(-1, 3), name="strip")


def instance_from_quads(n_quads: int, views, widths=None) -> cov.Instance:
    """Views given as iterables of quad indices on a strip (:func:`strip`)."""
    m = strip(n_quads, widths)
    quads = [np.asarray(list(q), dtype=np.int64) for q in views]
    rows = np.concatenate([np.full(2 * len(q), v) for v, q in enumerate(quads)] + [np.zeros(0, np.int64)])
    cols = np.concatenate([np.stack([2 * q, 2 * q + 1], axis=1).ravel() for q in quads] + [np.zeros(0, np.int64)])
    seen = sp.csr_matrix((np.ones(len(rows), bool), (rows, cols)), shape=(len(quads), m.n_faces))
    seen.sum_duplicates()
    return cov.Instance(m, seen)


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
