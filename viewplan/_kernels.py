"""Compiled inner loop of the cover-state update (numba).

Adding a view changes a few thousand counters scattered over large arrays; as NumPy calls
that is dozens of passes plus per-call overhead, while one compiled pass over exactly the
touched entries is linear and tight. Scoring the candidates stays vectorised NumPy.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, inline="always")
def _boundary(c, n):
    return 1.0 if c > 0 and (c < n or n == 1) else 0.0


@njit(cache=True)
def cover_faces(new, face_areas, face_edges, edge_lengths, edge_face_count, edge_counts,
                seen_indptr, seen_rows, k, k_positions, ve_indptr, ve_rows,
                gain, overlap, fresh, delta_length, edge_mark):
    """Mark faces ``new`` covered and update every per-candidate quantity; returns ΔL of the cover.

    ``seen_indptr/seen_rows`` is the views x faces matrix in CSC, ``k`` the uncovered faces per
    (view, edge) in CSC over edges (``ve_indptr/ve_rows``), ``k_positions[p, j]`` where the j-th
    edge of the face of seen nonzero ``p`` sits in ``k``; ``edge_mark`` is all-zero scratch (E,).
    """
    touched = np.empty(3 * len(new), dtype=np.int64)
    n_touched = 0
    for f in new:
        for j in range(3):
            e = face_edges[f, j]
            if edge_mark[e] == 0:
                edge_mark[e] = 1
                touched[n_touched] = e
                n_touched += 1
    # remove the old boundary contributions of touched edges, for the cover and each candidate
    d_cover = 0.0
    for t in range(n_touched):
        e = touched[t]
        c, n, length = edge_counts[e], edge_face_count[e], edge_lengths[e]
        base = _boundary(c, n)
        d_cover -= length * base
        for p in range(ve_indptr[e], ve_indptr[e + 1]):
            delta_length[ve_rows[p]] -= length * (_boundary(c + k[p], n) - base)
    # cover the faces: counts per edge, gains and overlaps per candidate, uncovered counts k
    for f in new:
        for j in range(3):
            edge_counts[face_edges[f, j]] += 1
        for p in range(seen_indptr[f], seen_indptr[f + 1]):
            v = seen_rows[p]
            gain[v] -= face_areas[f]
            overlap[v] += 1
            fresh[v] -= 1
            for j in range(3):
                k[k_positions[p, j]] -= 1
    # add the new contributions back
    for t in range(n_touched):
        e = touched[t]
        c, n, length = edge_counts[e], edge_face_count[e], edge_lengths[e]
        base = _boundary(c, n)
        d_cover += length * base
        for p in range(ve_indptr[e], ve_indptr[e + 1]):
            delta_length[ve_rows[p]] += length * (_boundary(c + k[p], n) - base)
        edge_mark[e] = 0
    return d_cover
