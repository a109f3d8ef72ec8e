"""Closed, consistently oriented meshes: which side is out, and which points lie outside.

From a point outside a closed surface, the nearest surface along any ray is where the ray enters
the solid, a face turned towards the point: faces turned away can be left out of a view without
changing what it sees. This module says when that holds (:func:`facing`).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .mesh import Mesh


def orientation(mesh: Mesh) -> int:
    """+1 when the mesh's non-degenerate faces close a surface whose faces turn outwards (every
    edge has two faces, which run it in opposite directions, and the enclosed volume is positive),
    -1 when they all turn inwards, 0 when the surface is open, non-manifold or inconsistently wound."""
    good = ~mesh.degenerate
    if not good.any() or np.any(mesh.edge_face_count != 2):
        return 0
    faces, edges = mesh.faces[good], mesh.face_edges[good]
    forward = faces == mesh.edges[edges, 0]  # each face side runs its edge from the lower vertex up
    balance = np.bincount(edges.ravel(), np.where(forward, 1, -1).ravel(), minlength=len(mesh.edges))
    if np.any(balance != 0):
        return 0
    v = mesh.vertices[faces]
    volume = float(np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum())
    return 0 if volume == 0 else (1 if volume > 0 else -1)


@njit(cache=True)
def _winding(points, vertices, faces, out):
    for k in range(len(points)):
        total = 0.0
        for f in range(len(faces)):
            a = vertices[faces[f, 0]] - points[k]
            b = vertices[faces[f, 1]] - points[k]
            c = vertices[faces[f, 2]] - points[k]
            la, lb, lc = np.sqrt(a @ a), np.sqrt(b @ b), np.sqrt(c @ c)
            det = a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) + a[2] * (
                b[0] * c[1] - b[1] * c[0])
            total += 2.0 * np.arctan2(det, la * lb * lc + (a @ b) * lc + (a @ c) * lb + (b @ c) * la)
        out[k] = total / (4.0 * np.pi)


def winding_number(points: np.ndarray, mesh: Mesh) -> np.ndarray:
    """(P,) generalised winding numbers of ``points`` (P, 3) with respect to the mesh: about 1 inside
    a closed outward surface, 0 outside (the solid angle of every triangle, summed)."""
    points = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    out = np.empty(len(points))
    good = mesh.nondegenerate_faces
    _winding(points, mesh.vertices, np.ascontiguousarray(mesh.faces[good]), out)
    return out


def facing(mesh: Mesh, positions: np.ndarray) -> np.ndarray:
    """(V,) int8 per camera centre (V, 3): +1 where only the faces turned towards it can be nearest
    (a closed outward surface seen from outside), -1 where only those turned away can (a closed
    inward one), 0 where either can (open surfaces, and cameras inside or on the solid)."""
    side = orientation(mesh)
    out = np.zeros(len(positions), dtype=np.int8)
    if side == 0:
        return out
    lo, hi = mesh.vertices.min(axis=0), mesh.vertices.max(axis=0)
    near = np.all((positions >= lo) & (positions <= hi), axis=1)
    outside = ~near
    if near.any():
        outside[near] = np.abs(winding_number(positions[near], mesh)) < 0.5
    out[outside] = side
    return out
