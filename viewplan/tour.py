"""Tours and flights over the selected views: order, safe legs, battery-sized flights.

A leg between two waypoints is the shortest path that keeps out of the *safety sphere* (the mesh's
bounding sphere grown by a margin): the straight segment when it clears the sphere, else tangent,
arc, tangent in the plane through both points and the centre. Arcs are flown as a polyline whose
chords touch the sphere, so every flown point is outside it; lengths are the polyline's.

Tours: exact Held-Karp in floating point up to :data:`EXACT_MAX` nodes; above, the LKH-style local
search of ``fast_tsp`` (MIT, Rust, no dependencies: OR-Tools pins an older protobuf than our gRPC
stubs need, and LKH's licence, and so elkai's, forbids commercial use), polished by 2-opt and Or-opt
on the float distances, and never longer than the nearest-neighbour tour. Flights: the fewest
closed flights within a length budget, exact by subset dynamic programming up to
:data:`EXACT_MAX` views, else the optimal split of the tour into consecutive flights.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .errors import InvalidInputError

#: Held-Karp (tours) and subset DP (flights) up to this many nodes besides the start.
EXACT_MAX = 12
#: Largest angle one chord of a detour arc spans (radians): the polyline is < 0.06% longer than the arc.
ARC_STEP = math.radians(5.0)


@dataclass(frozen=True)
class Sphere:
    """The region legs must not enter: centre (3,) and radius (mesh units; 0: no obstacle). The legs
    of an object in free space; :class:`viewplan.motion.FlightLegs` plans them in a scene."""

    center: np.ndarray
    radius: float

    def plan(self, pts: np.ndarray, names: list[str], takeoff: bool = False):
        """(n, n) leg lengths between ``pts`` (n, 3) and ``path(i, j)``, the (k, 3) polyline flown.

        Raises
        ------
        InvalidInputError
            A point inside the sphere (``tour_margin``).
        """
        dist = np.linalg.norm(pts - self.center, axis=1)
        inside = np.flatnonzero(dist < self.radius)
        if len(inside):
            short = self.radius - float(dist.min())
            raise InvalidInputError(
                f"{names[int(inside[0])]} lies inside the safety sphere (radius {self.radius:.6g} mesh units about "
                f"the object's centre); every waypoint must be outside it: lower the margin by more than "
                f"{short:.6g}", "tour_margin")
        return distance_matrix(pts, self), lambda i, j: leg_path(pts[i], pts[j], self)

    def to_dict(self) -> dict:
        return {"safety_sphere": {"center": np.asarray(self.center).tolist(), "radius": self.radius}}


def leg_path(p: np.ndarray, q: np.ndarray, sphere: Sphere) -> np.ndarray:
    """(k, 3) polyline from ``p`` to ``q`` (both included) outside ``sphere``.

    Raises ``ValueError`` when ``p`` or ``q`` lies inside the sphere.
    """
    p, q = np.asarray(p, float), np.asarray(q, float)
    r = sphere.radius
    a, b = p - sphere.center, q - sphere.center
    la, lb = np.linalg.norm(a), np.linalg.norm(b)
    if r <= 0 or not _segment_hits(a, b, r):
        return np.stack([p, q])
    if la < r or lb < r:
        raise ValueError("waypoint inside the safety sphere")
    ua = a / la
    e = b - (b @ ua) * ua  # in-plane direction perpendicular to a, towards b
    if np.linalg.norm(e) < 1e-12 * lb:  # antipodal: any plane through both points will do
        e = np.cross(ua, [1.0, 0.0, 0.0] if abs(ua[0]) < 0.9 else [0.0, 1.0, 0.0])
    e /= np.linalg.norm(e)
    theta = math.atan2(b @ e, b @ ua)
    phi0, phi1 = math.acos(min(1.0, r / la)), theta - math.acos(min(1.0, r / lb))
    m = max(1, math.ceil((phi1 - phi0) / ARC_STEP))
    step = (phi1 - phi0) / m
    # vertices at radius r / cos(step / 2): each chord between them touches the sphere at its middle
    rho = r / math.cos(0.5 * step) * (1 + 1e-9)
    phis = phi0 + step * np.arange(m + 1)
    arc = sphere.center + rho * (np.cos(phis)[:, None] * ua + np.sin(phis)[:, None] * e)
    return np.vstack([p, arc, q])


def _segment_hits(a: np.ndarray, b: np.ndarray, r: float) -> bool:
    """Whether the segment a -> b (relative to the centre) comes closer than r to it."""
    d = b - a
    t = 0.0 if d @ d == 0 else float(np.clip(-(a @ d) / (d @ d), 0.0, 1.0))
    return float(np.linalg.norm(a + t * d)) < r


def path_length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum())


def distance_matrix(points: np.ndarray, sphere: Sphere) -> np.ndarray:
    """(n, n) symmetric leg lengths between ``points`` (n, 3)."""
    n = len(points)
    d = np.zeros((n, n))
    for i, j in itertools.combinations(range(n), 2):
        d[i, j] = d[j, i] = path_length(leg_path(points[i], points[j], sphere))
    return d


def tour_cost(d: np.ndarray, order, closed: bool) -> float:
    order = list(order)
    cost = sum(d[a, b] for a, b in itertools.pairwise(order))
    return float(cost + (d[order[-1], order[0]] if closed and len(order) > 1 else 0.0))


def held_karp(d: np.ndarray):
    """Exact shortest paths from node 0 over every subset of the other nodes.

    Returns ``(cost, parent)``: ``cost[mask, j]`` is the shortest path from 0 visiting exactly the
    nodes of ``mask`` (bit ``k`` = node ``k + 1``) and ending at node ``j + 1``; ``inf`` when ``j`` is
    not in ``mask``.
    """
    k = len(d) - 1
    cost = np.full((1 << k, k), np.inf)
    parent = np.full((1 << k, k), -1, dtype=np.int64)
    inner = d[1:, 1:]
    for j in range(k):
        cost[1 << j, j] = d[0, j + 1]
    for mask in range(1, 1 << k):
        row = cost[mask]
        if not np.isfinite(row).any():
            continue
        out = [j for j in range(k) if not mask >> j & 1]
        if not out:
            continue
        # extend every end j of this mask by every node not in it
        cand = row[:, None] + inner[:, out]  # (k, len(out))
        best = cand.argmin(axis=0)
        for col, j in enumerate(out):
            nxt = mask | 1 << j
            if cand[best[col], col] < cost[nxt, j]:
                cost[nxt, j], parent[nxt, j] = cand[best[col], col], best[col]
    return cost, parent


def _unwind(parent: np.ndarray, mask: int, j: int) -> list[int]:
    order = []
    while j >= 0:
        order.append(j + 1)
        mask, j = mask & ~(1 << j), parent[mask, j]
    return [0, *order[::-1]]


def exact_tour(d: np.ndarray, closed: bool) -> list[int]:
    """Shortest tour (closed) or path (open) from node 0 through every node, by Held-Karp."""
    n = len(d)
    if n <= 2:
        return list(range(n))
    cost, parent = held_karp(d)
    full = (1 << (n - 1)) - 1
    ends = cost[full] + (d[1:, 0] if closed else 0.0)
    return _unwind(parent, full, int(ends.argmin()))


def nearest_neighbour(d: np.ndarray) -> list[int]:
    order, left = [0], set(range(1, len(d)))
    while left:
        nxt = min(left, key=lambda j: (d[order[-1], j], j))
        order.append(nxt)
        left.remove(nxt)
    return order


def heuristic_tour(d: np.ndarray, closed: bool) -> list[int]:
    """fast_tsp's local search on the rounded distances, then float 2-opt / Or-opt from node 0."""
    import fast_tsp

    n = len(d)
    scale = 65000.0 / max(float(d.max()), 1e-300)
    ints = np.rint(d * scale).astype(np.int64)
    tour = fast_tsp.find_tour(ints, duration_seconds=min(2.0, 0.1 + 0.005 * n), stop_when_converged=True)
    i = tour.index(0)
    tour = tour[i:] + tour[:i]
    if not closed:  # drop the longer of node 0's two tour edges, keep 0 first
        if d[0, tour[1]] < d[0, tour[-1]]:
            tour = [0, *tour[1:][::-1]]
    return improve(d, tour, closed)


def improve(d: np.ndarray, order: list[int], closed: bool) -> list[int]:
    """2-opt and Or-opt (moving runs of 1-3 nodes, either way round) until no move shortens the
    tour by more than a relative 1e-12; node 0 stays first. Each move is priced by its changed edges."""
    order = list(order)
    n = len(order)
    eps = 1e-12 * max(tour_cost(d, order, closed), 1e-300)
    improved = True
    while improved:
        improved = False
        for i in range(1, n - 1):  # 2-opt: reverse order[i..j]
            for j in range(i + 1, n):
                a, b, c = order[i - 1], order[i], order[j]
                e = order[j + 1] if j + 1 < n else (order[0] if closed else None)
                delta = d[a, c] - d[a, b] + (d[b, e] - d[c, e] if e is not None else 0.0)
                if delta < -eps:
                    order[i:j + 1] = order[i:j + 1][::-1]
                    improved = True
        for run in (1, 2, 3):  # Or-opt: move order[i:i+run] elsewhere
            i = 1
            while i + run <= n:
                seg = order[i:i + run]
                rest = order[:i] + order[i + run:]
                p, nx = order[i - 1], _next(order, i + run - 1, closed)
                gain = d[p, seg[0]] + (d[seg[-1], nx] - d[p, nx] if nx is not None else 0.0)
                best, where = -eps, None
                for k in range(1, len(rest) + 1):
                    u, w = rest[k - 1], rest[k] if k < len(rest) else (rest[0] if closed else None)
                    for s in (seg, seg[::-1]):
                        add = d[u, s[0]] + (d[s[-1], w] - d[u, w] if w is not None else 0.0)
                        if add - gain < best:
                            best, where = add - gain, (k, s)
                if where is not None:
                    k, s = where
                    order = rest[:k] + s + rest[k:]
                    improved = True
                i += 1
    return order


def _next(order: list[int], i: int, closed: bool):
    return order[i + 1] if i + 1 < len(order) else (order[0] if closed else None)


def solve(d: np.ndarray, closed: bool = True) -> list[int]:
    """A short tour from node 0 over every node of the distance matrix ``d`` (n, n).

    Exact up to :data:`EXACT_MAX` + 1 nodes; never longer than the nearest-neighbour tour.
    """
    n = len(d)
    if n <= EXACT_MAX + 1:
        return exact_tour(d, closed)
    nn = improve(d, nearest_neighbour(d), closed)
    found = heuristic_tour(d, closed)
    return min((found, nn), key=lambda o: tour_cost(d, o, closed))


def split_flights(d: np.ndarray, budget: float, cap: int | None = None) -> list[list[int]]:
    """The fewest closed flights from node 0 that visit every other node, each of length <= budget
    and (``cap``) over at most that many nodes.

    Exact (then the shortest total length among the fewest) up to :data:`EXACT_MAX` other nodes, by
    dynamic programming over subsets; above, the optimal split of a good tour into consecutive
    flights (fewest, then shortest), each flight then re-ordered. Each flight is ``[0, a, b, ...]``.
    """
    k = len(d) - 1
    if k == 0:
        return []
    if k <= EXACT_MAX:
        return _exact_flights(d, budget, cap)
    tour = solve(d, closed=True)[1:]
    best = None
    for seq in (tour, tour[::-1]):
        flights = _split_sequence(d, seq, budget, cap)
        total = sum(tour_cost(d, f, True) for f in flights)
        if best is None or (len(flights), total) < best[0]:
            best = ((len(flights), total), flights)
    return [solve_sub(d, f[1:]) for f in best[1]]


def solve_sub(d: np.ndarray, nodes: list[int]) -> list[int]:
    """The shortest closed flight from node 0 over ``nodes``, as node indices of ``d``."""
    idx = [0, *nodes]
    order = solve(d[np.ix_(idx, idx)], closed=True)
    return [idx[i] for i in order]


def _split_sequence(d: np.ndarray, seq: list[int], budget: float, cap: int | None = None) -> list[list[int]]:
    """Cut ``seq`` into consecutive closed flights of at most ``cap`` nodes: fewest, then shortest
    total (exact DP)."""
    n = len(seq)
    best = [(0, 0.0, -1)] + [(math.inf, math.inf, -1)] * n  # (flights, length, cut) over prefixes
    for end in range(1, n + 1):
        inner = 0.0
        for start in range(end, 0, -1):  # flight over seq[start-1 : end]
            if cap is not None and end - start + 1 > cap:
                break
            if start < end:
                inner += d[seq[start - 1], seq[start]]
            length = d[0, seq[start - 1]] + inner + d[seq[end - 1], 0]
            if length > budget * (1 + 1e-12):
                if start < end:
                    break  # longer flights only grow (triangle inequality)
                continue
            cand = (best[start - 1][0] + 1, best[start - 1][1] + length, start - 1)
            if cand[:2] < best[end][:2]:
                best[end] = cand
    flights, end = [], n
    while end > 0:
        cut = best[end][2]
        flights.append([0, *seq[cut:end]])
        end = cut
    return flights[::-1]


def _exact_flights(d: np.ndarray, budget: float, cap: int | None = None) -> list[list[int]]:
    k = len(d) - 1
    cost, parent = held_karp(d)
    closed = cost + d[1:, 0][None, :]
    closed_best = closed.min(axis=1)  # shortest closed flight over each subset
    feasible = closed_best <= budget * (1 + 1e-12)
    if cap is not None:
        feasible &= np.array([bin(m).count("1") <= cap for m in range(1 << k)])
    full = (1 << k) - 1
    # (flights, length) to cover each mask; partitions enumerated by the subset holding its lowest bit
    value = [(math.inf, math.inf)] * (1 << k)
    choice = [0] * (1 << k)
    value[0] = (0, 0.0)
    for mask in range(1, full + 1):
        low = mask & -mask
        rest = mask ^ low
        sub = rest
        while True:
            part = sub | low
            if feasible[part]:
                prev = value[mask ^ part]
                cand = (prev[0] + 1, prev[1] + closed_best[part])
                if cand < value[mask]:
                    value[mask], choice[mask] = cand, part
            if sub == 0:
                break
            sub = (sub - 1) & rest
    flights, mask = [], full
    while mask:
        part = choice[mask]
        flights.append(_unwind(parent, part, int(closed[part].argmin())))
        mask ^= part
    return sorted(flights, key=lambda f: f[1])


@dataclass
class Tour:
    """The views of a plan in flying order, with every leg and (optionally) the flights."""

    order: list[int]  # view indices, a permutation of the plan's views
    tour_length: float  # mesh units, the sum of the legs
    closed: bool
    start: list[float]  # (3,) take-off point
    legs: list[dict]  # {"from", "to" (view index or "start"), "length", "path" [[x, y, z], ...], "flight" (from 1)}
    space: Sphere  # or viewplan.motion.FlightLegs: what planned the legs
    flights: list[dict] | None = None  # {"views": [...], "length"} when a flight budget is given
    max_flight_length: float | None = None
    max_waypoints: int | None = None

    def to_dict(self) -> dict:
        d = {"order": self.order, "tour_length": self.tour_length, "tour_closed": self.closed,
             "tour_start": self.start, "legs": self.legs, **self.space.to_dict()}
        if self.flights is not None:
            d["flights"] = self.flights
            d["max_flight_length"] = self.max_flight_length
            d["max_waypoints"] = self.max_waypoints
        return d


def plan_tour(views, positions: np.ndarray, space, start=None, closed: bool = True,
              max_flight_length: float | None = None, max_waypoints: int | None = None) -> Tour:
    """Order the views ``views`` (whose camera positions are ``positions`` (V, 3)) into a tour.

    Parameters
    ----------
    space : Sphere or viewplan.motion.FlightLegs
        Plans the legs (``space.plan``): around a safety sphere, or collision-free in a scene.
    start : (3,) or None
        Take-off point; ``None``: the first view's position (that view is flown first).
    closed : bool
        Return to the start at the end.
    max_flight_length : float or None
        Split into the fewest flights, each from the start and back within this length.
    max_waypoints : int or None
        ... and each with at most this many waypoints (views and detour points, take-off and landing
        not counted), as flight apps limit a mission.
    The lengths the order is planned with may shrink when a leg is flown (a roadmap path,
    shortcut): the order and flights are then planned again, until every leg flown has its flown length.

    Raises
    ------
    InvalidInputError
        A waypoint inside the safety sphere (``tour_margin``), a flight budget shorter than some
        view's out-and-back (``max_flight_length``), or an open tour with flights (``tour_closed``).
    FlightError
        A leg the scene's planner cannot join (:class:`viewplan.motion.FlightLegs`).
    """
    views = [int(v) for v in views]
    if not views:
        raise InvalidInputError("the plan has no views to order", "tour")
    given = start is not None
    start_pt = np.asarray(start, float) if given else np.asarray(positions[views[0]], float)
    pts = np.vstack([start_pt, positions[views]]) if given else np.asarray(positions[views], float)
    label = (lambda i: "start" if i == 0 else views[i - 1]) if given else (lambda i: views[i])
    names = ["the tour start" if label(i) == "start" else f"view {label(i)}" for i in range(len(pts))]
    d, leg_of = space.plan(pts, names, takeoff=given)
    d = np.array(d, dtype=float)
    routed: dict[tuple[int, int], np.ndarray] = {}
    changed = [0]  # legs whose flown length differs from the matrix's

    def leg(a: int, b: int) -> np.ndarray:
        key = (min(a, b), max(a, b))
        if key not in routed:
            routed[key] = leg_of(*key)
            length = path_length(routed[key])
            if length != d[a, b]:
                d[a, b] = d[b, a] = length
                changed[0] += 1
        return routed[key] if a <= b else routed[key][::-1]

    def legs_of(node_orders):
        legs, order = [], []
        for k, nodes in enumerate(node_orders):
            seq = list(nodes) + ([nodes[0]] if closed and len(nodes) > 1 else [])
            for a, b in itertools.pairwise(seq):
                path = leg(a, b)
                legs.append({"from": label(a), "to": label(b), "length": path_length(path), "path": path.tolist(),
                             "flight": k + 1})
            order += [label(i) for i in nodes if not (given and i == 0) and label(i) not in order]
        return legs, order

    flights = None
    if max_flight_length is not None or max_waypoints is not None:
        if not closed:
            raise InvalidInputError("flights start and end at the start point; ask for a closed tour", "tour_closed")
        budget = math.inf if max_flight_length is None else max_flight_length
        cap = max_waypoints
        while True:  # detours add waypoints: fewer views per flight until every flight fits
            out_back = d[0] * 2
            worst = int(out_back.argmax())
            if out_back[worst] > budget * (1 + 1e-12):
                raise InvalidInputError(f"must be at least {out_back[worst]:.6g} mesh units: the out-and-back "
                                        f"flight to view {label(worst)} is that long", "max_flight_length")
            before = changed[0]
            groups = split_flights(d, budget, cap) or [[0]]
            legs, order = legs_of(groups)
            if changed[0] > before:
                continue  # lengths changed: plan the flights again
            most = max(_waypoints_per_flight(legs).values(), default=0)
            if max_waypoints is None or most <= max_waypoints:
                break
            if cap == 1:
                raise InvalidInputError(f"must be at least {most}: one view and its detours take that many "
                                        "waypoints", "max_waypoints")
            cap = min(cap, len(d))
            cap = max(1, min(cap - 1, cap * max_waypoints // most))  # views in the share the detours leave
        # without a take-off point the first view is the start: flown by the first flight only
        flights = [{"views": [label(i) for i in g if i != 0 or (not given and k == 0)], "length": tour_cost(d, g, True)}
                   for k, g in enumerate(groups)]
    else:
        while True:
            before = changed[0]
            legs, order = legs_of([solve(d, closed)])
            if changed[0] == before:
                break
    return Tour(order=order, tour_length=float(sum(leg["length"] for leg in legs)), closed=closed,
                start=start_pt.tolist(), legs=legs, space=space, flights=flights,
                max_flight_length=max_flight_length, max_waypoints=max_waypoints)


def _waypoints_per_flight(legs: list[dict]) -> dict[int, int]:
    """Flight -> its views and detour points (every leg's end but the landing, and its path's inner points)."""
    out: dict[int, int] = {}
    for leg in legs:
        out[leg["flight"]] = out.get(leg["flight"], 0) + len(leg["path"]) - 2 + (leg["to"] != "start")
    return out
