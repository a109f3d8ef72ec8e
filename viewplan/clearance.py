"""Exact distances from points to a mesh's surface: how far a camera or a leg of its flight keeps
from the object.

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
    from scipy.spatial import cKDTree  # here: a JobSpec (which reads the scene) loads no scipy

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    tri = mesh.vertices[mesh.faces]
    centers = tri.mean(axis=1)
    reach = float(np.linalg.norm(tri - centers[:, None], axis=2).max())
    tree = cKDTree(centers)
    k = min(8, len(centers))
    _, near = tree.query(points, k=k)
    near = np.asarray(near).reshape(len(points), k)
    upper = _distances(np.repeat(points, k, axis=0), tri[near.ravel()]).reshape(len(points), k).min(axis=1)
    # every triangle that could be nearer: its centroid within the upper bound plus the largest reach
    cand = tree.query_ball_point(points, upper + reach)
    counts = np.array([len(c) for c in cand])
    if counts.sum() == 0:
        return upper
    faces = np.concatenate([np.asarray(c, dtype=np.int64) for c in cand])
    d = _distances(np.repeat(points, counts, axis=0), tri[faces])
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    has = counts > 0
    best = np.full(len(points), np.inf)
    best[has] = np.minimum.reduceat(d, starts[has])
    return np.minimum(upper, best)


def _distances(p: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(n,) distance from each point of (n, 3) ``p`` to its triangle of (n, 3, 3) ``tri``."""
    return np.linalg.norm(closest_on_triangles(p, tri[:, 0], tri[:, 1], tri[:, 2]) - p, axis=1)


def path_points(path, spacing: float, limit: int = 20_000) -> np.ndarray:
    """Points along a polyline (k, 3) at most ``spacing`` apart (fewer when that would pass ``limit``)."""
    path = np.asarray(path, dtype=np.float64)
    if len(path) < 2:
        return path
    seg = np.diff(path, axis=0)
    lengths = np.linalg.norm(seg, axis=1)
    step = max(spacing, lengths.sum() / limit, 1e-12)
    pts = [path[:1]]
    for start, d, length in zip(path[:-1], seg, lengths, strict=True):
        n = max(1, int(np.ceil(length / step)))
        pts.append(start + d * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(pts)
