"""Compiled per-view kernel of the surface visibility rule (numba).

For every face the test projects its centroid and takes the face the renderer drew at that
pixel: the visible surface there. The centroid is occluded when the segment from the camera to
it crosses that face's plane clearly before reaching it: a depth test whose comparison depth
follows the surface's exact slope across the pixel, not the one sample at the pixel centre.
One pass over the faces with a handful of branches each; as NumPy it would be dozens of
full-size temporaries per view.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _occludes(center, normal, origin, d, s_max):
    """Whether the segment origin + s d (the centroid at s = 1) crosses the plane through
    ``center`` with ``normal`` at some 0 < s < s_max."""
    denom = normal[0] * d[0] + normal[1] * d[1] + normal[2] * d[2]
    if denom == 0.0:
        return False  # edge-on plane: no crossing to place
    q0, q1, q2 = center[0] - origin[0], center[1] - origin[1], center[2] - origin[2]
    s = (normal[0] * q0 + normal[1] * q1 + normal[2] * q2) / denom
    return 0.0 < s < s_max


@njit(cache=True)
def centroid_visible(centers, normals, faces, origin, rotation, tan_half, znear, zfar, raw_ids, slack_px, out):
    """Fill ``out[j]`` with whether camera (origin, rotation) sees the centroid of ``faces[j]``.

    ``rotation`` is camera-to-world (columns right, up, backward); ``raw_ids`` is the (H, W)
    ID image with face + 1 per pixel, 0 for background, row 0 at the bottom; ``slack_px`` is how
    far, in pixel footprints at the centroid's depth, a plane may lie in front and still count as
    the same surface.
    """
    h, w = raw_ids.shape
    aspect = w / h
    for j in range(len(faces)):
        out[j] = False
        f = faces[j]
        d = centers[f] - origin
        lx = d[0] * rotation[0, 0] + d[1] * rotation[1, 0] + d[2] * rotation[2, 0]
        ly = d[0] * rotation[0, 1] + d[1] * rotation[1, 1] + d[2] * rotation[2, 1]
        depth = -(d[0] * rotation[0, 2] + d[1] * rotation[1, 2] + d[2] * rotation[2, 2])
        if depth <= znear or depth >= zfar:
            continue
        x = lx / (depth * tan_half * aspect)
        y = ly / (depth * tan_half)
        if abs(x) >= 1.0 or abs(y) >= 1.0:
            continue
        px = (x + 1.0) * 0.5 * w
        py = (y + 1.0) * 0.5 * h
        dist = np.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
        s_max = 1.0 - slack_px * depth * 2.0 * tan_half / h / dist  # footprint: depth * 2 tan / h per pixel
        o = np.int64(raw_ids[min(int(py), h - 1), min(int(px), w - 1)]) - 1
        if o >= 0:
            visible = o == f or not _occludes(centers[o], normals[o], origin, d, s_max)
        else:
            # background at the centroid's pixel: on a silhouette, where the surface drawn on the
            # neighbouring pixel centres is what may hide it (nothing drawn there: it stands alone)
            visible = True
            c0 = min(max(int(np.floor(px - 0.5)), 0), max(w - 2, 0))
            r0 = min(max(int(np.floor(py - 0.5)), 0), max(h - 2, 0))
            for r in range(r0, min(r0 + 2, h)):
                for c in range(c0, min(c0 + 2, w)):
                    o = np.int64(raw_ids[r, c]) - 1
                    if o >= 0 and o != f and _occludes(centers[o], normals[o], origin, d, s_max):
                        visible = False
        out[j] = visible
