"""Generated surfaces of any size, for benchmarks and tests that must run without mesh files."""

from __future__ import annotations

import numpy as np

from .mesh import Mesh, from_arrays


def rough_sphere(n_faces: int, seed: int = 0, noise: float = 0.0, name: str | None = None) -> Mesh:
    """A closed, scan-like surface of about ``n_faces`` triangles: a cube sphere (12 k² faces,
    k = round(sqrt(n_faces / 12))) pushed out and in by a few broad bumps, which hide parts of it
    from most directions, and a fine roughness of a few faces' width; ``noise`` moves every vertex
    along its radius by that fraction of the radius times a standard normal sample, like a noisy
    scan (0.03 folds the surface over itself at a million faces).

    Returns a watertight :class:`Mesh` of 12 k² faces and 6 k² + 2 vertices, radius about 1.
    """
    k = max(1, int(round(np.sqrt(n_faces / 12))))
    t = np.linspace(-1.0, 1.0, k + 1)
    u, v = (a.ravel() for a in np.meshgrid(t, t, indexing="ij"))
    one = np.ones_like(u)
    sides = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            p = np.empty((len(u), 3))
            p[:, axis] = sign * one
            p[:, (axis + 1) % 3] = u if sign > 0 else v
            p[:, (axis + 2) % 3] = v if sign > 0 else u
            sides.append(p)
    points = np.concatenate(sides)
    key = np.round(points * k).astype(np.int64)  # grid points shared by two or three sides are one vertex
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    i, j = np.meshgrid(np.arange(k), np.arange(k), indexing="ij")
    a = (i * (k + 1) + j).ravel()
    quad = np.stack([a, a + k + 1, a + k + 2, a + 1], axis=1)
    tris = np.concatenate([quad[:, [0, 1, 2]], quad[:, [0, 2, 3]]])
    faces = np.concatenate([inverse[tris + s * (k + 1) ** 2] for s in range(6)])
    vertices = points[first]
    vertices /= np.linalg.norm(vertices, axis=1, keepdims=True)
    rng = np.random.default_rng(seed)
    radius = np.ones(len(vertices))
    for scale, count, freq in ((0.12, 6, 2.5), (0.04, 12, 9.0), (0.006, 16, 6.0 * np.sqrt(k))):
        dirs = rng.standard_normal((count, 3)) * freq
        phase = rng.uniform(0, 2 * np.pi, count)
        radius += scale * np.sin(vertices @ dirs.T + phase).mean(axis=1) * np.sqrt(count)
    radius *= 1 + noise * rng.standard_normal(len(radius))
    vertices *= radius[:, None]
    return from_arrays(vertices, faces, name=name or f"rough-sphere-{len(faces)}")
