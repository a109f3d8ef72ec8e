"""Exact distances from points to a mesh's surface: how far a camera keeps from the object.

The closest point on each candidate triangle is found by the region tests of Ericson (Real-Time
Collision Detection, 5.1.5); a k-d tree over the face centroids limits the candidates without
losing exactness: a triangle is at least its centroid's distance less its circumradius away.
"""

from __future__ import annotations

import numpy as np

from .mesh import Mesh


def closest_on_triangles(p: np.ndarray, a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """(n, 3) closest point to each ``p[i]`` on the triangle ``a[i], b[i], c[i]`` (all (n, 3))."""
    def dot(u, v):
        return np.einsum("ij,ij->i", u, v)

    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = dot(ab, ap), dot(ac, ap)
    bp, cp = p - b, p - c
    d3, d4 = dot(ab, bp), dot(ac, bp)
    d5, d6 = dot(ab, cp), dot(ac, cp)
    va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = va + vb + vc
        out = a + ab * (vb / denom)[:, None] + ac * (vc / denom)[:, None]  # inside the face
        regions = [  # from the last test to the first, so the first that holds is written last
            ((va <= 0) & (d4 - d3 >= 0) & (d5 - d6 >= 0),
             b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)))[:, None]),  # edge BC
            ((vb <= 0) & (d2 >= 0) & (d6 <= 0), a + ac * (d2 / (d2 - d6))[:, None]),  # edge AC
            ((d6 >= 0) & (d5 <= d6), c),  # vertex C
            ((vc <= 0) & (d1 >= 0) & (d3 <= 0), a + ab * (d1 / (d1 - d3))[:, None]),  # edge AB
            ((d3 >= 0) & (d4 <= d3), b),  # vertex B
            ((d1 <= 0) & (d2 <= 0), a),  # vertex A
        ]
        for mask, point in regions:
            out[mask] = point[mask]
    bad = ~np.isfinite(out).all(axis=1)  # a degenerate triangle: its nearest vertex
    if bad.any():
        verts = np.stack([a[bad], b[bad], c[bad]], axis=1)
        nearest = np.argmin(np.linalg.norm(verts - p[bad, None], axis=2), axis=1)
        out[bad] = verts[np.arange(bad.sum()), nearest]
    return out


def surface_distance(points, mesh: Mesh) -> np.ndarray:
    """(m,) distance from each of (m, 3) ``points`` to the nearest point of ``mesh``'s surface."""
    return Surface(mesh).nearest(points)[1]


class Surface:
    """A mesh's faces indexed for closest-point queries: built once, queried as often as needed."""

    def __init__(self, mesh: Mesh):
        from scipy.spatial import cKDTree  # here: a JobSpec (which reads the scene) loads no scipy

        self.mesh = mesh
        self.tri = mesh.vertices[mesh.faces]
        centers = self.tri.mean(axis=1)
        self.reach = float(np.linalg.norm(self.tri - centers[:, None], axis=2).max())
        self.tree = cKDTree(centers)

    def nearest(self, points) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(m, 3) nearest point of the surface to each of (m, 3) ``points``, (m,) its distance and
        (m,) int64 the face it lies on."""
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        tri, tree = self.tri, self.tree
        k = min(8, len(tri))
        _, near = tree.query(points, k=k)
        near = np.asarray(near).reshape(len(points), k)
        # every triangle that could be nearer than the k nearest centroids' triangles: its centroid
        # within their distance plus the largest reach
        upper = _distances(np.repeat(points, k, axis=0), tri[near.ravel()])[1].reshape(len(points), k).min(axis=1)
        cand = tree.query_ball_point(points, upper + self.reach)
        counts = np.array([len(c) for c in cand])
        faces = np.concatenate([np.asarray(c, dtype=np.int64) for c in cand] + [near.ravel()])
        owner = np.concatenate([np.repeat(np.arange(len(points)), counts), np.repeat(np.arange(len(points)), k)])
        closest, d = _distances(points[owner], tri[faces])
        order = np.lexsort((d, owner))  # each point's nearest first
        first = order[np.searchsorted(owner[order], np.arange(len(points)))]
        return closest[first], d[first], faces[first]


def _distances(p: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) closest point on, and (n,) distance to, its triangle of (n, 3, 3) ``tri`` from each
    point of (n, 3) ``p``."""
    q = closest_on_triangles(p, tri[:, 0], tri[:, 1], tri[:, 2])
    return q, np.linalg.norm(q - p, axis=1)
