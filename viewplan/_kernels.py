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


#: Edges with at most this many faces keep, per candidate, a bit mask of the faces it sees.
MASK_FACES = 8
_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], dtype=np.int64)


@njit(cache=True)
def _next_view(lo, n, ef_faces, fv_indptr, fv_views, ptr):
    """The smallest view not yet passed over in the view lists of an edge's ``n`` faces (-1 when
    all are done), with the bit mask of the faces (first :data:`MASK_FACES`) that it sees and their
    count; the lists' pointers ``ptr`` move past it."""
    v = -1
    for i in range(n):
        f = ef_faces[lo + i]
        if ptr[i] < fv_indptr[f + 1] and (v < 0 or fv_views[ptr[i]] < v):
            v = fv_views[ptr[i]]
    mask, count = 0, 0
    if v >= 0:
        for i in range(n):
            f = ef_faces[lo + i]
            if ptr[i] < fv_indptr[f + 1] and fv_views[ptr[i]] == v:
                ptr[i] += 1
                count += 1
                if i < MASK_FACES:
                    mask |= 1 << i
    return v, mask, count


@njit(cache=True)
def edge_candidate_counts(ef_indptr, ef_faces, fv_indptr, fv_views):
    """(E,) candidates that see some but not all faces of each edge, and (E,) those that see all
    of them (edges with more than :data:`MASK_FACES` faces count every candidate as the first kind)."""
    n_edges = len(ef_indptr) - 1
    partial, full = np.zeros(n_edges, dtype=np.int64), np.zeros(n_edges, dtype=np.int64)
    ptr = np.empty(max(1, np.max(np.diff(ef_indptr))), dtype=np.int64)
    for e in range(n_edges):
        lo, n = ef_indptr[e], ef_indptr[e + 1] - ef_indptr[e]
        for i in range(n):
            ptr[i] = fv_indptr[ef_faces[lo + i]]
        while True:
            v, mask, count = _next_view(lo, n, ef_faces, fv_indptr, fv_views, ptr)
            if v < 0:
                break
            if n <= MASK_FACES and count == n:
                full[e] += 1
            else:
                partial[e] += 1
    return partial, full


@njit(cache=True)
def edge_candidate_lists(ef_indptr, ef_faces, fv_indptr, fv_views, edge_lengths, indptr, split,
                         rows, masks, delta_length):
    """Fill ``rows`` and ``masks`` (laid out by ``indptr`` and ``split`` from
    :func:`edge_candidate_counts`) and add each candidate's boundary length on its own to
    ``delta_length``, edge by edge (the order of a sum over the (V, E) matrix's columns)."""
    ptr = np.empty(max(1, np.max(np.diff(ef_indptr))), dtype=np.int64)
    for e in range(len(ef_indptr) - 1):
        lo, n = ef_indptr[e], ef_indptr[e + 1] - ef_indptr[e]
        for i in range(n):
            ptr[i] = fv_indptr[ef_faces[lo + i]]
        a, b = indptr[e], split[e]
        while True:
            v, mask, count = _next_view(lo, n, ef_faces, fv_indptr, fv_views, ptr)
            if v < 0:
                break
            if n <= MASK_FACES and count == n:
                rows[b], masks[b] = v, mask
                b += 1
            else:
                rows[a], masks[a] = v, mask
                a += 1
            delta_length[v] += edge_lengths[e] * _boundary(count, n)


#: Face states in the kernel's view of the covered mask (a bool array seen as uint8).
_OPEN, _COVERED, _NEW = 0, 1, 2


@njit(cache=True, nogil=True)  # beside the branch and bound's thread in `best`
def cover_faces(new, face_areas, face_edges, edge_lengths, edge_face_count, state,
                ef_indptr, ef_faces, seen_indptr, seen_rows, ve_indptr, ve_rows, masks, split,
                gain, overlap, delta_length, edge_mark):
    """Mark faces ``new`` covered and update every per-candidate quantity; returns ΔL of the cover.

    ``state`` is the (F,) covered mask as uint8; the new faces read 2 while their edges are
    updated (one load per face tells open, covered and new apart) and 1 on return.
    ``seen_indptr/seen_rows`` is the views x faces matrix in CSC (view lists per face, sorted),
    ``ve_indptr/ve_rows/masks/split`` the candidates seeing some face of each edge with their
    masks (:attr:`viewplan.coverage.Instance.edge_candidates`), ``ef_*`` the faces of each edge;
    ``edge_mark`` (E,) is all-zero scratch.

    Per touched edge e, a candidate v's union X ∪ F_v covers ``c + k`` faces of e, k being the
    uncovered faces of e that v sees: the bits of v's mask over e's uncovered faces or, on edges
    with many faces, a walk of e's candidate list beside each face's (sorted) view list; its term
    moves from before to after covering the new faces. Candidates that see every face of e (from
    ``split[e]`` on) always cover all of it, so their term changes only when the cover's own
    boundary on e does: inside a newly covered patch they are skipped. The edge loop is written
    out here rather than called: as a function (even marked inline) it cost a third of an add.
    """
    touched = np.empty(3 * len(new), dtype=np.int64)
    n_touched = 0
    widest = 1
    for f in new:
        state[f] = _NEW
        for j in range(3):
            e = face_edges[f, j]
            if edge_mark[e] == 0:
                edge_mark[e] = 1
                touched[n_touched] = e
                n_touched += 1
                widest = max(widest, ef_indptr[e + 1] - ef_indptr[e])
    ptr = np.empty(widest, dtype=np.int64)
    before, after = np.empty(widest + 1), np.empty(widest + 1)
    d_cover = 0.0
    for t in range(n_touched):
        e = touched[t]
        edge_mark[e] = 0
        n, length = edge_face_count[e], edge_lengths[e]
        lo, hi = ef_indptr[e], ef_indptr[e + 1]
        open_before, open_after, c0, k_new = 0, 0, 0, 0
        for i in range(lo, hi):  # the covered count is read off the faces, so no state stores it
            st = state[ef_faces[i]]
            bit = 1 << (i - lo) if i - lo < MASK_FACES else 0
            if st == _NEW:
                open_before |= bit
                k_new += 1
            elif st == _COVERED:
                c0 += 1
            else:
                open_before |= bit
                open_after |= bit
        c1 = c0 + k_new
        b0, b1 = _boundary(c0, n), _boundary(c1, n)
        # the candidate's contribution for each k, before and after: few values, no branches below
        for k in range(hi - lo + 1):
            before[k] = length * (_boundary(c0 + k, n) - b0)
            after[k] = length * (_boundary(c1 + k, n) - b1)
        if hi - lo <= MASK_FACES:
            for p in range(ve_indptr[e], split[e]):
                m = masks[p]
                delta_length[ve_rows[p]] += after[_POPCOUNT[m & open_after]] - before[_POPCOUNT[m & open_before]]
            if b0 != b1:  # a full mask holds every open face: one term for all of them
                d = after[_POPCOUNT[open_after]] - before[_POPCOUNT[open_before]]
                for p in range(split[e], ve_indptr[e + 1]):
                    delta_length[ve_rows[p]] += d
        else:
            for i in range(lo, hi):
                ptr[i - lo] = seen_indptr[ef_faces[i]]
            for p in range(ve_indptr[e], ve_indptr[e + 1]):
                v = ve_rows[p]
                kb, ka = 0, 0
                for i in range(lo, hi):
                    f = ef_faces[i]
                    q = ptr[i - lo]
                    if q < seen_indptr[f + 1] and seen_rows[q] == v:
                        ptr[i - lo] = q + 1
                        if state[f] != _COVERED:
                            kb += 1
                            if state[f] == _OPEN:
                                ka += 1
                delta_length[v] += after[ka] - before[kb]
        d_cover += length * (b1 - b0)
    for f in new:  # gains and overlaps per candidate
        state[f] = _COVERED
        for p in range(seen_indptr[f], seen_indptr[f + 1]):
            v = seen_rows[p]
            gain[v] -= face_areas[f]
            overlap[v] += 1
    return d_cover


@njit(cache=True, nogil=True)
def cover_area(new, face_areas, state, seen_indptr, seen_rows, gain, overlap):
    """:func:`cover_faces` for a cover state without a boundary: mark faces ``new`` covered and
    update each candidate's area gain and overlap, in the same order (the same sums, bit for bit)."""
    for f in new:
        state[f] = _COVERED
        for p in range(seen_indptr[f], seen_indptr[f + 1]):
            v = seen_rows[p]
            gain[v] -= face_areas[f]
            overlap[v] += 1


@njit(cache=True)
def row_sums(indptr, indices, weights):
    """(R,) float64 sum of ``weights`` over each row's columns, in row order (a sparse product's
    order, without the float copy of the matrix that it makes)."""
    out = np.zeros(len(indptr) - 1)
    for r in range(len(indptr) - 1):
        total = 0.0
        for p in range(indptr[r], indptr[r + 1]):
            total += weights[indices[p]]
        out[r] = total
    return out


@njit(cache=True)
def transpose(indptr, indices, n_cols, rows):
    """The transpose of a CSR pattern: fills ``rows`` (nnz,) with each column's rows, ascending, and
    returns the (n_cols + 1,) int64 column pointer."""
    ptr = np.zeros(n_cols + 1, dtype=np.int64)
    for p in range(len(indices)):
        ptr[indices[p] + 1] += 1
    for c in range(n_cols):
        ptr[c + 1] += ptr[c]
    fill = ptr[:-1].copy()
    for r in range(len(indptr) - 1):
        for p in range(indptr[r], indptr[r + 1]):
            c = indices[p]
            rows[fill[c]] = r
            fill[c] += 1
    return ptr


@njit(cache=True)
def _is_subset(indptr, indices, a, b):
    """Whether sorted row a is a subset of sorted row b."""
    i, j, ea, eb = indptr[a], indptr[b], indptr[a + 1], indptr[b + 1]
    if ea - i > eb - j:
        return False
    while i < ea:
        while j < eb and indices[j] < indices[i]:
            j += 1
        if j == eb or indices[j] != indices[i]:
            return False
        i += 1
        j += 1
    return True


@njit(cache=True)
def strict_supersets(ef_indptr, ef_faces, face_row, indptr, indices):
    """(R,) bool: rows that strictly contain the row of a face sharing an edge with one of theirs
    (``face_row``: each face's row, -1 for faces that are not rows)."""
    out = np.zeros(len(indptr) - 1, dtype=np.bool_)
    for e in range(len(ef_indptr) - 1):
        for p in range(ef_indptr[e], ef_indptr[e + 1]):
            for q in range(p + 1, ef_indptr[e + 1]):
                a, b = face_row[ef_faces[p]], face_row[ef_faces[q]]
                if a < 0 or b < 0 or a == b:
                    continue
                if _is_subset(indptr, indices, a, b):
                    out[b] = True
                elif _is_subset(indptr, indices, b, a):
                    out[a] = True
    return out


@njit(cache=True)
def row_bits(indptr, indices, n_cols):
    """(R, ceil(n_cols / 64)) uint64: each sorted row of a bool CSR matrix as a bit set."""
    bits = np.zeros((len(indptr) - 1, (n_cols + 63) // 64), dtype=np.uint64)
    for r in range(len(indptr) - 1):
        for p in range(indptr[r], indptr[r + 1]):
            c = indices[p]
            bits[r, c >> 6] |= np.uint64(1) << np.uint64(c & 63)
    return bits


@njit(cache=True)
def nonminimal_rows(indptr, indices, bits, order, key, start, stop, head, nxt, out):
    """Mark ``out[r]`` for the rows ``order[start:stop]`` that strictly contain an earlier, minimal
    row; the rest join the minimal rows, filed under their column ``key[r]``.

    ``order`` lists the rows by size, so a row's strict subsets all come before it; a subset m of r
    has ``key[m]`` among r's columns, so only those lists are searched. ``head`` (columns) and ``nxt``
    (rows) hold the lists between calls, so the work can be split to check a clock in between."""
    words = bits.shape[1]
    for t in range(start, stop):
        r = order[t]
        size = indptr[r + 1] - indptr[r]
        found = False
        for p in range(indptr[r], indptr[r + 1]):
            m = head[indices[p]]
            while m >= 0:
                if indptr[m + 1] - indptr[m] < size:
                    inside = True
                    for w in range(words):
                        if bits[m, w] & ~bits[r, w]:
                            inside = False
                            break
                    if inside:
                        found = True
                        break
                m = nxt[m]
            if found:
                break
        if found:
            out[r] = True
        else:
            nxt[r] = head[key[r]]
            head[key[r]] = r


@njit(cache=True)
def _in_range(dirs, a, b, cos_max, cos_min):
    c = dirs[a, 0] * dirs[b, 0] + dirs[a, 1] * dirs[b, 1] + dirs[a, 2] * dirs[b, 2]
    return cos_max <= c <= cos_min


@njit(cache=True)
def pairable_entries(indptr, dirs, cos_max, cos_min, out):
    """Marks ``out`` (nnz,) bool where a face's candidate (one entry of its view list) has a partner
    in that list whose angle at the face lies in range, and returns how many such pairs there are:
    unit directions ``dirs`` (nnz, 3), the range as cosines (of the largest and of the smallest angle)."""
    n = 0
    for f in range(len(indptr) - 1):
        for a in range(indptr[f], indptr[f + 1]):
            for b in range(a + 1, indptr[f + 1]):
                if _in_range(dirs, a, b, cos_max, cos_min):
                    out[a] = True
                    out[b] = True
                    n += 1
    return n


@njit(cache=True)
def add_paired_view(view, row, indptr, views, dirs, cos_max, cos_min, counts, partnered, paired):
    """Adds ``view`` (its faces ``row``) to a cover state: ``counts`` (F,) views per face, ``paired``
    (F,) whether two selected views triangulate the face, ``partnered`` (nnz,) whether a face's
    candidate has a selected partner in range (then selecting it pairs the face)."""
    for f in row:
        counts[f] += 1
        lo, hi = indptr[f], indptr[f + 1]
        p = lo + np.searchsorted(views[lo:hi], view)
        if partnered[p]:
            paired[f] = True
        for q in range(lo, hi):
            if q != p and _in_range(dirs, p, q, cos_max, cos_min):
                partnered[q] = True


@njit(cache=True)
def pairs_in_range(indptr, dirs, cos_max, cos_min, n):
    """(n,) int64 ``a`` and (n,) ``b`` (a < b): the entries of each of the ``n`` pairs of a face's
    candidates whose angle at the face lies in range (:func:`pairable_entries` counts them), face by face."""
    out_a, out_b = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
    n = 0
    for f in range(len(indptr) - 1):
        for a in range(indptr[f], indptr[f + 1]):
            for b in range(a + 1, indptr[f + 1]):
                if _in_range(dirs, a, b, cos_max, cos_min):
                    out_a[n], out_b[n] = a, b
                    n += 1
    return out_a, out_b
