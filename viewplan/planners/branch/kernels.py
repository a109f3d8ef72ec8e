"""Kernels of one node of the search: adding and removing a view, the bound of a view after another,
the views to branch on, and the search over the last two views by bit sets."""

from __future__ import annotations

import numpy as np
from numba import njit

from .bits import missing_over, popcount


@njit(cache=True, nogil=True)
def add_view(v, vc_indptr, vc_indices, cv_indptr, cv_indices, w, cnt, gain, sign):
    """Add (sign 1) or remove (sign -1) view v; the change in covered weight."""
    change = 0
    for p in range(vc_indptr[v], vc_indptr[v + 1]):
        r = vc_indices[p]
        if sign > 0:
            cnt[r] += 1
            first = cnt[r] == 1
        else:
            cnt[r] -= 1
            first = cnt[r] == 0
        if first:
            change += sign * w[r]
            for q in range(cv_indptr[r], cv_indptr[r + 1]):
                gain[cv_indices[q]] -= sign * w[r]
    return change



@njit(cache=True, nogil=True, inline="always")
def gain_after(u, c, gain, gain0, overlap):
    """Upper bound on what u adds after the chosen views and c (see the package docstring)."""
    return gain[u] - max(0, overlap[c, u] - min(gain0[c] - gain[c], gain0[u] - gain[u]))



@njit(cache=True, nogil=True, inline="always")
def insert_top(top, m, x):
    """Keep top[:m] the m largest values seen, in decreasing order."""
    if x > top[m - 1]:
        j = m - 1
        while j > 0 and top[j - 1] < x:
            top[j] = top[j - 1]
            j -= 1
        top[j] = x



@njit(cache=True, nogil=True)
def pair_scratch(n_views, n_words):
    """Work arrays of `pair_search`."""
    u64, i64 = np.uint64, np.int64
    return (np.zeros(n_words, dtype=u64), np.zeros(n_words, dtype=u64), np.zeros(n_views, dtype=i64),
            np.zeros(2 * n_views, dtype=i64), np.zeros(n_views, dtype=np.int8))



@njit(cache=True, nogil=True, inline="always")
def _rarest_views(ub, skip, slack, cap, excluded, classes, w, cv_indptr, cv_indices, mark, out):
    """The allowed views (but ``skip``) of the classes of ``ub``, taken in the order of ``classes``
    (rarest first), until those weigh more than ``slack``, into ``out``: their number; -1 when
    all of ``ub`` fits the slack, -2 when they would be more than ``cap``."""
    n = 0
    acc = 0
    for r in classes:
        if not ub[r >> 6] & (np.uint64(1) << np.uint64(r & 63)):
            continue
        for q in range(cv_indptr[r], cv_indptr[r + 1]):
            u = cv_indices[q]
            if excluded[u] == 0 and u != skip and mark[u] == 0:
                mark[u] = 1
                out[n] = u
                n += 1
        acc += w[r]
        if acc > slack or n > cap:
            break
    for i in range(n):
        mark[out[i]] = 0
    return -2 if n > cap else (n if acc > slack else -1)



@njit(cache=True, nogil=True)
def pair_search(gain, ubits, c0, need, slack, excluded, gain0, overlap, bits, w, classes, cv_indptr, cv_indices,
                span, s, pair):
    """Two more views after the chosen ones (and c0 when c0 >= 0) that add ``need``, leaving at
    most ``slack`` uncovered; ``gain`` and ``ubits`` are the gains and uncovered classes before c0.
    ``classes`` lists (at least) those uncovered classes, rarest first. Writes the two views into
    ``pair``. The search's branching rule applies: one of the two sees one of the
    rarest uncovered classes that together weigh more than the slack, so c runs over their views,
    largest bound on its gain first; its partner over the views of the rarest classes c leaves
    (over all views by their bound when those are many, as at RCC < 1), priced exactly by bit sets
    after a bound."""
    n_views, n_words = bits.shape
    ub, rest, bound, cand, mark = s
    for t in range(n_words):
        ub[t] = ubits[t] & ~bits[c0, t] if c0 >= 0 else ubits[t]
    if need <= 0:  # nothing more is needed
        pair[0], pair[1] = c0, c0
        return True
    most = 0
    for u in range(n_views):  # bounds on each allowed view's gain after c0
        bound[u] = 0
        if excluded[u] == 0:
            bound[u] = gain_after(u, c0, gain, gain0, overlap) if c0 >= 0 else gain[u]
            most = max(most, bound[u])
    if c0 >= 0:
        for t in range(n_words):  # what c0 takes (rest is scratch until the first views)
            rest[t] = bits[c0, t] & ubits[t]
        for u in range(n_views):
            # a view whose bound is below need - most is in no pair; for the others, what c0
            # takes of u by the shared bits of each word times its lightest weight
            if excluded[u] == 0 and bound[u] >= need - most:
                lo = 0
                for t in range(n_words):
                    lo += np.int64(popcount(bits[u, t] & rest[t])) * span[0, t]
                bound[u] = min(bound[u], gain[u] - lo)
    # the views that may be in a pair, by bound; none when the two best bounds fall short (one
    # view may be enough alone: the only one left)
    n_by = 0
    for u in range(n_views):
        if excluded[u] == 0 and bound[u] >= need - most:
            cand[n_by] = u
            n_by += 1
    by_bound = cand[:n_by][np.argsort(-bound[cand[:n_by]], kind="mergesort")]
    if n_by == 0 or bound[by_bound[0]] + (bound[by_bound[1]] if n_by > 1 else 0) < need:
        return False
    n_c = _rarest_views(ub, -1, slack, n_views, excluded, classes, w, cv_indptr, cv_indices, mark, cand)
    top = 0  # by_bound[top:] holds every view that may be in a pair, not tried or excluded
    sub = cand[:n_c].copy()
    tried = np.int64(n_views + 1)  # a c tried is nobody's partner later; cleared on return
    found = False
    partners = cand[n_c:]
    for c in sub[np.argsort(-bound[sub], kind="mergesort")]:
        while top < n_by and excluded[by_bound[top]] != 0:
            top += 1
        p = top  # c's best possible partner: the first view after it not tried
        while p < n_by and (excluded[by_bound[p]] != 0 or by_bound[p] == c):
            p += 1
        other = bound[by_bound[p]] if p < n_by else 0
        if bound[c] + other < need:
            break  # c runs by its bound: no later one reaches the need either
        excluded[c] = tried
        g, g_lo = bound[c], gain[c]  # bounds on c's gain after c0: upper, and lower (by the heaviest weights)
        if g + other < need:
            continue
        for t in range(n_words):
            if c0 >= 0:
                g_lo -= np.int64(popcount(bits[c, t] & bits[c0, t] & ubits[t])) * span[1, t]
            rest[t] = ub[t] & ~bits[c, t]
        # at RCC 1 the partner sees the rarest class c leaves; below, the views of the rarest classes
        # that outweigh the slack are most of them (and costly to list), so all views are scanned
        cap = n_views // 4 if slack == 0 else 0
        n_p = _rarest_views(rest, c, slack, cap, excluded, classes, w, cv_indptr, cv_indices, mark, partners)
        if n_p == -1:  # c alone is enough
            pair[0], pair[1] = c, c
            found = True
            break
        for j in range(n_by if n_p == -2 else n_p):
            u = by_bound[j] if n_p == -2 else partners[j]
            if n_p == -2 and bound[u] < need - g:
                break  # by their bound, no later view adds enough
            if excluded[u] != 0:
                continue
            # as `gain_after`, with u's gain after c0 bounded by bound[u] (the bound grows with it)
            after = bound[u] - max(0, overlap[c, u] - min(gain0[c] - g_lo, gain0[u] - bound[u]))
            if after >= need - g and not missing_over(rest, bits[u], w, span, slack):
                pair[0], pair[1] = c, u
                found = True
                break
        if found:
            break
    for c in sub:
        if excluded[c] == tried:
            excluded[c] = 0
    return found



@njit(cache=True, nogil=True, inline="always")
def branch_views(classes, n_classes, acc, slack, cap, allowed, excluded, w, cv_indptr, cv_indices, listed, out):
    """The allowed views of ``classes[:n_classes]`` in order (classes with none are skipped), into
    ``out``, until ``acc`` plus the classes' weight passes ``slack`` or ``cap`` views are listed:
    (views listed, that weight). ``listed`` is (V,) scratch."""
    listed[:] = False
    n = 0
    for t in range(n_classes):
        r = classes[t]
        if allowed[r] == 0:
            continue
        for q in range(cv_indptr[r], cv_indptr[r + 1]):
            u = cv_indices[q]
            if excluded[u] == 0 and not listed[u]:
                listed[u] = True
                out[n] = u
                n += 1
        acc += w[r]
        if acc > slack or n >= cap:
            break
    return n, acc
