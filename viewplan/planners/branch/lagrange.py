"""The LP relaxation's bound by its Lagrangian dual, at nodes with 3 to 8 views to go and for their
children (see the package docstring)."""

from __future__ import annotations

import numpy as np
from numba import njit

#: Subgradient steps of the Lagrangian bound (:func:`lagrange`, below RCC 1) at a node with m
#: views to go, by m (none at m < 3, where pairs are priced exactly, or past the end)...
LAG_STEPS = np.array([0, 0, 0, 5, 12, 12, 12, 12, 12], dtype=np.int64)


#: ... and after each child searched, with that child excluded, from the last iterate rather than
#: the best one (docs/planning.md has the measurements).
LAG_RESTEPS = 3


#: Polyak's steps aim this share of the total below the need; the direction keeps LAG_BETA of the
#: last one (fewer steps than plain subgradients, docs/planning.md); a bound prunes only below the need by
#: LAG_EPS of the total (float sums of at most a few 10^5 terms err by far less).
LAG_AIM, LAG_BETA, LAG_EPS = 0.002, 0.3, 1e-9



@njit(cache=True, nogil=True, inline="always")
def list_uncovered(classes, cnt, out):
    """The classes of ``classes`` that no chosen view sees, in that order, into ``out``: their number."""
    n = 0
    for r in classes:
        if cnt[r] == 0:
            out[n] = r
            n += 1
    return n



@njit(cache=True, nogil=True, inline="always")
def top_views(price, excluded, m, top_v, top_p):
    """The m allowed views of highest price into top_v (prices into top_p), in decreasing order;
    -1 and 0 past the allowed views."""
    top_v[:m] = -1
    top_p[:m] = 0.0
    for u in range(len(price)):
        x = price[u]
        if excluded[u] != 0 or x <= top_p[m - 1]:
            continue
        j = m - 1
        while j > 0 and top_p[j - 1] < x:
            top_p[j], top_v[j] = top_p[j - 1], top_v[j - 1]
            j -= 1
        top_p[j], top_v[j] = x, u



@njit(cache=True, nogil=True)
def lagrange(theta, uncovered, n_unc, wf, excluded, m, iters, target, vc_indptr, vc_indices, cv_indptr,
             cv_indices, price, best_price, best_theta, hits, direction, top_v, top_p):
    """An upper bound on the weight that m allowed views add to the chosen ones (a share of the
    total), by the LP relaxation's Lagrangian dual: for any class prices p_r = w_r theta_r with
    theta in [0, 1], m views add at most sum_r (w_r - p_r) + the m highest view prices
    sum_{r in v} p_r (over uncovered r). Projected subgradient steps on theta (Polyak's, towards
    ``target``), from theta as given, which it leaves at the last iterate; stops once below target.
    Returns (bound, its sum_r (w_r - p_r)), with the best iterate's view prices in ``best_price``
    and its theta in ``best_theta`` (over the uncovered classes)."""
    best, best_base = np.inf, 0.0
    price[:] = 0.0
    base = 0.0
    for t in range(n_unc):
        r = uncovered[t]
        pr = wf[r] * theta[r]
        base += wf[r] - pr
        if pr > 0.0:
            for q in range(cv_indptr[r], cv_indptr[r + 1]):
                price[cv_indices[q]] += pr
    for it in range(iters):
        top_views(price, excluded, m, top_v, top_p)
        f = base + top_p[:m].sum()
        if f < best:
            best, best_base = f, base
            best_price[:] = price
            for t in range(n_unc):
                best_theta[uncovered[t]] = theta[uncovered[t]]
        if best < target or it == iters - 1:
            break
        for j in range(m):  # the subgradient: w_r (views of the top m seeing r - 1)
            v = top_v[j]
            if v >= 0:
                for q in range(vc_indptr[v], vc_indptr[v + 1]):
                    hits[vc_indices[q]] += 1
        norm = 0.0
        for t in range(n_unc):
            r = uncovered[t]
            g = (1.0 - LAG_BETA) * (hits[r] - 1) + LAG_BETA * direction[r] if it > 0 else hits[r] - 1.0
            direction[r] = g
            if (g > 0 and theta[r] > 0.0) or (g < 0 and theta[r] < 1.0):
                norm += wf[r] * g * g
        step = (f - target) / norm if norm > 0.0 else 0.0
        for t in range(n_unc):  # prices move only with the classes whose theta does
            r = uncovered[t]
            g = direction[r]
            if g == 0:
                continue
            x = min(1.0, max(0.0, theta[r] - step * g))
            if x != theta[r]:
                delta = wf[r] * (x - theta[r])
                theta[r] = x
                base -= delta
                for q in range(cv_indptr[r], cv_indptr[r + 1]):
                    price[cv_indices[q]] += delta
        for j in range(m):
            v = top_v[j]
            if v >= 0:
                for q in range(vc_indptr[v], vc_indptr[v + 1]):
                    hits[vc_indices[q]] = 0
        if norm == 0.0:
            break
    return best, best_base



@njit(cache=True, nogil=True)
def child_bound(c, m, base, node_price, theta, wf, cnt, excluded, vc_indptr, vc_indices, cv_indptr, cv_indices,
                price, top_v, top_p):
    """`lagrange`'s bound for the child that adds c to a node with m views to go, by the node's
    prices: what c adds, the node's sum_r (w_r - p_r) less c's classes', and the m - 1 highest
    view prices over the classes c leaves (c's own is then 0)."""
    price[:] = node_price
    b = base
    for q in range(vc_indptr[c], vc_indptr[c + 1]):
        r = vc_indices[q]
        if cnt[r] == 0:
            pr = wf[r] * theta[r]
            b += pr
            for j in range(cv_indptr[r], cv_indptr[r + 1]):
                price[cv_indices[j]] -= pr
    top_views(price, excluded, m - 1, top_v, top_p)
    return b + top_p[:m - 1].sum()
