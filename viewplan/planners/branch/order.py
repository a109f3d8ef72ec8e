"""The order in which the branch and bound offers views: by gain per weight, kept in a heap."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def ratio_order(vc_indptr, vc_indices, cv_indptr, cv_indices, w, n_views):
    """(R,) classes in the order a greedy takes them to reach a weight with few views: next, the
    class whose views not yet listed are fewest per unit of weight (lowest index among ties).

    Below RCC 1 the search branches over the views of uncovered classes that outweigh the slack;
    the fewer those views, the smaller the tree. Taking the rarest classes first ignores weight,
    and on the shared meshes at RCC 0.99 lists 2-4x more views than this order at the root.
    An indexed heap: a class's key only falls (as its views get listed), so it only moves up."""
    n_rows = len(w)
    # views of each class not yet listed (a slice difference: np.diff is slow for numba to compile)
    fresh = (cv_indptr[1:] - cv_indptr[:-1]).astype(np.float64)
    key = fresh / w
    heap = np.arange(n_rows)
    pos = np.arange(n_rows)
    for i in range(n_rows // 2 - 1, -1, -1):
        _sift_down(heap, pos, key, i, n_rows)
    listed = np.zeros(n_views, dtype=np.bool_)
    out = np.empty(n_rows, dtype=np.int64)
    for n in range(n_rows):
        r = heap[0]
        out[n] = r
        heap[0] = heap[n_rows - 1 - n]
        pos[heap[0]] = 0
        pos[r] = -1
        _sift_down(heap, pos, key, 0, n_rows - 1 - n)
        for q in range(cv_indptr[r], cv_indptr[r + 1]):
            u = cv_indices[q]
            if listed[u]:
                continue
            listed[u] = True
            for p in range(vc_indptr[u], vc_indptr[u + 1]):
                c = vc_indices[p]
                if pos[c] >= 0:
                    fresh[c] -= 1.0
                    key[c] = fresh[c] / w[c]
                    _sift_up(heap, pos, key, pos[c])
    return out



@njit(cache=True, nogil=True, inline="always")
def _before(key, a, b):
    return key[a] < key[b] or (key[a] == key[b] and a < b)



@njit(cache=True, nogil=True)
def _sift_up(heap, pos, key, i):
    while i > 0:
        parent = (i - 1) >> 1
        if not _before(key, heap[i], heap[parent]):
            break
        heap[i], heap[parent] = heap[parent], heap[i]
        pos[heap[i]], pos[heap[parent]] = i, parent
        i = parent



@njit(cache=True, nogil=True)
def _sift_down(heap, pos, key, i, size):
    while True:
        first, left = i, 2 * i + 1
        if left < size and _before(key, heap[left], heap[first]):
            first = left
        if left + 1 < size and _before(key, heap[left + 1], heap[first]):
            first = left + 1
        if first == i:
            break
        heap[i], heap[first] = heap[first], heap[i]
        pos[heap[i]], pos[heap[first]] = i, first
        i = first
