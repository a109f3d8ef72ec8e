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
def _occludes(plane, d0, d1, d2, s_max):
    """Whether the segment origin + s d (the centroid at s = 1) crosses the plane (n, n . (c - origin))
    of a drawn face at some 0 < s < s_max."""
    denom = plane[0] * d0 + plane[1] * d1 + plane[2] * d2
    if denom == 0.0:
        return False  # edge-on plane: no crossing to place
    s = plane[3] / denom
    return 0.0 < s < s_max


@njit(cache=True)
def _planes(centers, normals, origin, raw_ids):
    """(H, W, 4) per pixel the plane of the face drawn there, as its normal n and n . (c - origin) for
    its centroid c (zeros on the background): each drawn face is read once per pixel, in image order,
    rather than once per face whose centroid falls there, in face order."""
    h, w = raw_ids.shape
    out = np.zeros((h, w, 4))
    for r in range(h):
        for c in range(w):
            o = np.int64(raw_ids[r, c]) - 1
            if o >= 0:
                q0, q1, q2 = centers[o, 0] - origin[0], centers[o, 1] - origin[1], centers[o, 2] - origin[2]
                n0, n1, n2 = normals[o, 0], normals[o, 1], normals[o, 2]
                out[r, c, 0], out[r, c, 1], out[r, c, 2] = n0, n1, n2
                out[r, c, 3] = n0 * q0 + n1 * q1 + n2 * q2
    return out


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
    planes = _planes(centers, normals, origin, raw_ids)
    for j in range(len(faces)):
        out[j] = False
        f = faces[j]
        d0, d1, d2 = centers[f, 0] - origin[0], centers[f, 1] - origin[1], centers[f, 2] - origin[2]
        lx = d0 * rotation[0, 0] + d1 * rotation[1, 0] + d2 * rotation[2, 0]
        ly = d0 * rotation[0, 1] + d1 * rotation[1, 1] + d2 * rotation[2, 1]
        depth = -(d0 * rotation[0, 2] + d1 * rotation[1, 2] + d2 * rotation[2, 2])
        if depth <= znear or depth >= zfar:
            continue
        x = lx / (depth * tan_half * aspect)
        y = ly / (depth * tan_half)
        if abs(x) >= 1.0 or abs(y) >= 1.0:
            continue
        px = (x + 1.0) * 0.5 * w
        py = (y + 1.0) * 0.5 * h
        dist = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        s_max = 1.0 - slack_px * depth * 2.0 * tan_half / h / dist  # footprint: depth * 2 tan / h per pixel
        row, col = min(int(py), h - 1), min(int(px), w - 1)
        o = np.int64(raw_ids[row, col]) - 1
        if o >= 0:
            visible = o == f or not _occludes(planes[row, col], d0, d1, d2, s_max)
        else:
            # background at the centroid's pixel: on a silhouette, where the surface drawn on the
            # neighbouring pixel centres is what may hide it (nothing drawn there: it stands alone)
            visible = True
            c0 = min(max(int(np.floor(px - 0.5)), 0), max(w - 2, 0))
            r0 = min(max(int(np.floor(py - 0.5)), 0), max(h - 2, 0))
            for r in range(r0, min(r0 + 2, h)):
                for c in range(c0, min(c0 + 2, w)):
                    o = np.int64(raw_ids[r, c]) - 1
                    if o >= 0 and o != f and _occludes(planes[r, c], d0, d1, d2, s_max):
                        visible = False
        out[j] = visible
