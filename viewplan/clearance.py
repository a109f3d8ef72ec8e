"""Exact distances from points to a mesh's surface: how far a camera or a leg of its flight keeps
from the object.

The closest point on each candidate triangle is found by the region tests of Ericson (Real-Time
Collision Detection, 5.1.5); a k-d tree over the face centroids limits the candidates without
losing exactness: a triangle is at least its centroid's distance less its circumradius away.
"""

from __future__ import annotations

from functools import cached_property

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
    """A mesh's faces indexed for closest-point queries: built once, queried as often as needed (the
    routing of a tour's legs asks thousands of times)."""

    def __init__(self, mesh: Mesh):
        from scipy.spatial import cKDTree  # here: a JobSpec (which reads the scene) loads no scipy

        self.mesh = mesh
        self.tri = mesh.vertices[mesh.faces]
        centers = self.tri.mean(axis=1)
        self.reach = float(np.linalg.norm(self.tri - centers[:, None], axis=2).max())
        self.tree = cKDTree(centers)

    @cached_property
    def side(self) -> int:
        """:func:`viewplan.solid.orientation`: +1 or -1 for a closed surface (turned out or in), 0 when open."""
        from .solid import orientation

        return orientation(self.mesh)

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


#: Routed legs are sampled this fraction of the clearance apart, and each sample must clear it by
#: half that spacing more: the distance to the surface changes no faster than a point moves, so
#: every point between two samples then keeps the clearance.
ROUTE_SPACING = 0.125
#: Detour points a routed leg may gain; a leg that needs more keeps those it got (and is reported).
ROUTE_MAX_POINTS = 32


def route(path, surface: Surface, clearance: float) -> np.ndarray:
    """(k', 3) the polyline ``path`` (k, 3) with detour points inserted until it keeps ``clearance``
    from the surface and stays out of a closed mesh: the worst sample is lifted out along the way
    from its nearest surface point to twice the clearance (and pushed out from the mesh's centre
    while that is still too near). The end points stay; next to one nearer than the clearance (a
    take-off point on the ground), the leg need only climb away from it at half a unit per unit."""
    path = np.asarray(path, dtype=np.float64)
    spacing = ROUTE_SPACING * clearance
    need = clearance + 0.5 * spacing
    center, radius = surface.mesh.bounding_sphere
    ends = path[[0, -1]]
    at_ends = surface.nearest(ends)[1]
    for _ in range(ROUTE_MAX_POINTS):
        pts, seg = _samples(path, spacing)
        signed, out = _signed(pts, surface)
        ramp = (at_ends[None] + 0.5 * np.linalg.norm(pts[:, None] - ends[None], axis=2)).min(axis=1)
        short = signed < np.minimum(need, ramp) * (1 - 1e-12)
        if not short.any():
            break
        i = int(np.flatnonzero(short)[np.argmin(signed[short])])
        k = int(seg[i])
        up = _across(path[k + 1] - path[k], out[i], pts[i] - center)
        lifted = pts[i] + (need - signed[i] + clearance) * up
        while _signed(lifted[None], surface)[0][0] < 1.5 * need and np.linalg.norm(lifted - center) <= radius + need:
            lifted = lifted + clearance * up  # on along the same way: out of the bounding sphere at worst
        path = np.insert(path, k + 1, lifted, axis=0)
    return path


def _across(along: np.ndarray, *preferred: np.ndarray) -> np.ndarray:
    """A unit vector at right angles to ``along``: the first ``preferred`` direction that is not
    parallel to it, made perpendicular (lifting a point along its leg would not move the leg)."""
    t = along / max(np.linalg.norm(along), 1e-300)
    for d in (*preferred, np.eye(3)[int(np.argmin(np.abs(t)))]):
        d = d - (d @ t) * t
        n = np.linalg.norm(d)
        if n > 1e-6 * max(1.0, float(np.abs(d).max(initial=0.0))):
            return d / n
    raise AssertionError("unreachable: a coordinate axis is never parallel to its least component")


def _signed(pts: np.ndarray, surface: Surface) -> tuple[np.ndarray, np.ndarray]:
    """(m,) distance to the surface, negative inside a closed mesh, and (m, 3) the unit direction
    out of the surface at the nearest point (towards the point outside, away from it inside). The
    side is the nearest face's: right wherever that point lies on the face or on an edge."""
    near, dist, face = surface.nearest(pts)
    mesh, side = surface.mesh, surface.side
    normal = mesh.face_normals[face] * (side or 1)
    away = pts - near
    if side:
        inside = np.einsum("ij,ij->i", away, normal) < 0
        dist = np.where(inside, -dist, dist)
        away = np.where(inside[:, None], -away, away)
    norm = np.linalg.norm(away, axis=1, keepdims=True)
    return dist, np.where(norm > 1e-12 * max(1.0, mesh.bounding_sphere[1]), away / np.maximum(norm, 1e-300), normal)


def _samples(path: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points along ``path`` at most ``spacing`` apart (its vertices included), and the segment of each."""
    pts, seg = [path[:1]], [np.zeros(1, dtype=np.int64)]
    for k, (a, b) in enumerate(zip(path[:-1], path[1:], strict=True)):
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / spacing)))
        pts.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
        seg.append(np.full(n, k, dtype=np.int64))
    return np.concatenate(pts), np.concatenate(seg)
