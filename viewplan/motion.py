"""Collision-free flight legs: the scene a drone flies in, and legs planned in it with OMPL.

The scene is the mesh, kept ``clearance`` away, above a floor (the ground plus the minimum
altitude) and below an optional ceiling. A point is free when FCL's distance from it to the mesh is
the clearance or more and its height lies between floor and ceiling; a straight segment is free when
its ends are and FCL's distance from the whole segment to the mesh is the clearance or more. That
test is exact, not sampled, and heights are linear along a segment, so its ends decide them. A
segment that keeps its distance from the surface cannot cross it, so a path that starts outside a
closed mesh stays outside; only the points a flight is asked to join are tested for being inside
(:func:`viewplan.solid.winding_number`).

A leg is the straight segment when that is free. Otherwise it is the shortest path through a PRM*
roadmap of the scene (OMPL, grown to :data:`ROADMAP_MILESTONES` with a fixed seed, built once per
scene and cached by its content), shortcut by OMPL's path simplifier. Pairs the roadmap does not
join are asked of RRT-Connect for :data:`LEG_SECONDS`. A leg no planner finds is a
:class:`FlightError` that names its ends and the reason, never a path through the object.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from .errors import FlightError
from .mesh import Mesh

#: Roadmap size: PRM* milestones sampled in the scene's box (a fixed count and seed: the same scene
#: gives the same roadmap whatever the machine's load).
ROADMAP_MILESTONES = 600
#: Roadmap neighbours each point to be joined is tried against.
JOIN_NEIGHBOURS = 24
#: Time RRT-Connect gets for a leg the roadmap does not join (seconds).
LEG_SECONDS = 2.0
#: The OMPL random seed of every roadmap and query.
SEED = 1
#: Roadmaps kept in memory (keyed by the scene's content).
CACHE_SIZE = 4

_ROADMAPS: OrderedDict[tuple, tuple[np.ndarray, np.ndarray]] = OrderedDict()


@dataclass(frozen=True)
class Scene:
    """Where a drone may fly: at least ``clearance`` from ``mesh`` (mesh units), with height along
    ``up`` (a unit (3,) vector) at least ``floor`` and at most ``ceiling`` (None: no limit)."""

    mesh: Mesh
    clearance: float
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    floor: float | None = None
    ceiling: float | None = None

    @cached_property
    def _fcl(self):
        import fcl

        model = fcl.BVHModel()
        model.beginModel(len(self.mesh.vertices), len(self.mesh.faces))
        model.addSubModel(np.asarray(self.mesh.vertices, float), np.asarray(self.mesh.faces, np.int32))
        model.endModel()
        return fcl.CollisionObject(model, fcl.Transform())

    @cached_property
    def closed(self) -> bool:
        from .solid import orientation

        return orientation(self.mesh) != 0

    @property
    def axis(self) -> np.ndarray:
        return np.asarray(self.up, float)

    def key(self) -> tuple:
        return (self.mesh.hash, self.clearance, self.up, self.floor, self.ceiling)

    def distance(self, a, b=None) -> float:
        """FCL's distance from point ``a`` (or the segment ``a``-``b``) to the mesh."""
        import fcl

        a = np.asarray(a, float)
        if b is None or np.array_equal(a, b):
            shape, tf = fcl.Sphere(0.0), fcl.Transform(np.eye(3), a)
        else:
            b = np.asarray(b, float)
            length = float(np.linalg.norm(b - a))
            shape, tf = fcl.Capsule(0.0, length), fcl.Transform(_rotation_to((b - a) / length), 0.5 * (a + b))
        return float(fcl.distance(fcl.CollisionObject(shape, tf), self._fcl, fcl.DistanceRequest(),
                                  fcl.DistanceResult()))

    def height_ok(self, p) -> bool:
        h = float(np.asarray(p, float) @ self.axis)
        return (self.floor is None or h >= self.floor - 1e-9) and (self.ceiling is None or h <= self.ceiling + 1e-9)

    def point_free(self, p) -> bool:
        return self.height_ok(p) and self.distance(p) >= self.clearance

    def segment_free(self, a, b) -> bool:
        return self.height_ok(a) and self.height_ok(b) and self.distance(a, b) >= self.clearance

    def why_not(self, p, name: str) -> str | None:
        """Why point ``p`` (called ``name``) cannot be flown to, or None when it can."""
        h = float(np.asarray(p, float) @ self.axis)
        if self.floor is not None and h < self.floor - 1e-9:
            return f"{name} is {self.floor - h:.4g} mesh units below the floor (the ground plus min_altitude)"
        if self.ceiling is not None and h > self.ceiling + 1e-9:
            return f"{name} is {h - self.ceiling:.4g} mesh units above the ceiling (max_altitude)"
        d = self.distance(p)
        if d < self.clearance:
            return f"{name} is {d:.4g} mesh units from the surface, nearer than min_clearance {self.clearance:g}"
        if self.closed:
            from .solid import winding_number

            if abs(winding_number(np.asarray(p, float)[None], self.mesh)[0]) >= 0.5:
                return f"{name} lies inside the object"
        return None

    def box(self, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The sampling box: the mesh and ``pts`` grown by twice the clearance and a tenth of their
        size, cut at the floor and the ceiling."""
        allp = np.vstack([self.mesh.vertices, pts])
        lo, hi = allp.min(axis=0), allp.max(axis=0)
        grow = 2 * self.clearance + 0.1 * float(np.linalg.norm(hi - lo))
        lo, hi = lo - grow, hi + grow
        k = int(np.argmax(np.abs(self.axis)))
        sign = float(np.sign(self.axis[k]))
        for limit, is_floor in ((self.floor, True), (self.ceiling, False)):
            if limit is None:
                continue
            v = sign * limit
            if is_floor == (sign > 0):
                lo[k] = max(lo[k], v)
            else:
                hi[k] = min(hi[k], v)
        return lo, hi


def _rotation_to(z: np.ndarray) -> np.ndarray:
    """(3, 3) rotation taking +z to the unit vector ``z`` (FCL's capsules lie along z)."""
    v, c = np.cross([0.0, 0.0, 1.0], z), float(z[2])
    if np.linalg.norm(v) < 1e-12:
        return np.eye(3) if c > 0 else np.diag([1.0, -1.0, -1.0])
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1 + c)


class _Space:
    """OMPL's view of a scene: a 3D box, the point and segment tests, a planner's setup."""

    def __init__(self, scene: Scene, lo: np.ndarray, hi: np.ndarray):
        from ompl import base as ob
        from ompl import util as ou

        ou.setLogLevel(ou.LogLevel.LOG_NONE)
        ou.RNG.setSeed(SEED)
        self.ob = ob
        self.space = ob.RealVectorStateSpace(3)
        bounds = ob.RealVectorBounds(3)
        for i in range(3):
            bounds.setLow(i, float(lo[i]))
            bounds.setHigh(i, float(max(hi[i], lo[i] + 1e-9)))
        self.space.setBounds(bounds)
        self.si = ob.SpaceInformation(self.space)
        self.si.setStateValidityChecker(lambda s: scene.point_free((s[0], s[1], s[2])))

        class Motion(ob.MotionValidator):
            def checkMotion(self, s1, s2, *_):
                return scene.segment_free((s1[0], s1[1], s1[2]), (s2[0], s2[1], s2[2]))

        self.motion = Motion(self.si)
        self.si.setMotionValidator(self.motion)
        self.si.setup()

    def state(self, p):
        s = self.space.allocState()
        s[0], s[1], s[2] = (float(x) for x in p)
        return s

    def path(self, pts):
        from ompl import geometric as og

        path = og.PathGeometric(self.si)
        for p in pts:
            path.append(self.state(p))
        return path

    @staticmethod
    def points(path) -> np.ndarray:
        return np.array([[path.getState(i)[k] for k in range(3)] for i in range(path.getStateCount())])


def roadmap(scene: Scene, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(m, 3) milestones and (e, 2) edges of the scene's PRM* roadmap in the box ``lo``-``hi``
    (cached by the scene and the box)."""
    key = (*scene.key(), tuple(np.round(lo, 12)), tuple(np.round(hi, 12)))
    if key in _ROADMAPS:
        _ROADMAPS.move_to_end(key)
        return _ROADMAPS[key]
    from ompl import geometric as og

    sp = _Space(scene, lo, hi)
    planner = og.PRMstar(sp.si)
    planner.setProblemDefinition(sp.ob.ProblemDefinition(sp.si))
    planner.setup()
    planner.growRoadmapPtc(sp.ob.PlannerTerminationCondition(
        lambda: planner.milestoneCount() >= ROADMAP_MILESTONES))
    data = sp.ob.PlannerData(sp.si)
    planner.getPlannerData(data)
    n = data.numVertices()
    verts = np.array([[data.getVertex(i).getState()[k] for k in range(3)] for i in range(n)]).reshape(-1, 3)
    edges = np.array([(i, j) for i in range(n) for j in data.getEdges(i) if i < j], dtype=np.int64).reshape(-1, 2)
    _ROADMAPS[key] = out = (verts, edges)
    while len(_ROADMAPS) > CACHE_SIZE:
        _ROADMAPS.popitem(last=False)
    return out


class FlightLegs:
    """Legs between points in a :class:`Scene`, for :func:`viewplan.tour.plan_tour`.

    A point that is not free (a take-off point on the ground) is joined by a vertical climb to the
    floor first, which must keep the clearance; every other point must be free.
    """

    def __init__(self, scene: Scene):
        self.scene = scene
        self.milestones = 0
        self.climbs = False  # whether the take-off point needed a climb (the first segment of its legs)

    def to_dict(self) -> dict:
        s = self.scene
        return {"flight_scene": {"clearance": s.clearance, "up": list(s.up), "floor": s.floor, "ceiling": s.ceiling,
                                 "takeoff_climb": self.climbs,
                                 "planner": "straight when free, else OMPL PRM* shortest path, shortcut; "
                                            "RRT-Connect for pairs the roadmap does not join",
                                 "roadmap_milestones": self.milestones}}

    def plan(self, pts: np.ndarray, names: list[str], takeoff: bool = False):
        """(n, n) leg lengths between ``pts`` (n, 3), and ``path(i, j)``, the (k, 3) polyline flown.
        ``takeoff``: the first point is a take-off point (:meth:`_climb`); every other must be free.

        Raises
        ------
        FlightError
            A point that cannot be flown to, or a pair no planner joins.
        """
        scene = self.scene
        pts = np.asarray(pts, float)
        n = len(pts)
        lift = [self._climb(p, name) if k == 0 and takeoff else self._free(p, name)
                for k, (p, name) in enumerate(zip(pts, names, strict=True))]
        nodes = np.array([c[-1] for c in lift])
        self.climbs = bool(takeoff and len(lift[0]) == 2)
        direct = np.zeros((n, n), dtype=bool)
        for i in range(n):
            for j in range(i + 1, n):
                direct[i, j] = direct[j, i] = scene.segment_free(nodes[i], nodes[j])
        np.fill_diagonal(direct, True)
        graph = None if direct.all() else self._graph(nodes, direct)
        climb = np.array([_length(c) for c in lift])
        d = np.zeros((n, n))
        mids: dict[tuple[int, int], np.ndarray] = {}
        for i in range(n):
            for j in range(i + 1, n):
                if direct[i, j]:
                    mids[(i, j)] = np.stack([nodes[i], nodes[j]])
                    through = float(np.linalg.norm(nodes[j] - nodes[i]))
                elif np.isfinite(graph[0][i, j]):
                    through = float(graph[0][i, j])  # the roadmap's length; shortcut when flown
                else:
                    mids[(i, j)] = self._rrt(nodes[i], nodes[j], names[i], names[j])
                    through = _length(mids[(i, j)])
                d[i, j] = d[j, i] = climb[i] + through + climb[j]

        def path(i: int, j: int) -> np.ndarray:
            a, b = min(i, j), max(i, j)
            if (a, b) not in mids:
                mids[(a, b)] = self._through(a, b, *graph[1:])
            out = _join(lift[a], mids[(a, b)], lift[b][::-1])
            return out if i <= j else out[::-1]

        return d, path

    def _climb(self, p: np.ndarray, name: str) -> np.ndarray:
        """(2, 3) the take-off point ``p`` and the point above it where the flight's free space starts:
        at the floor or higher, as high as it takes to be ``clearance`` from the surface. The climb is
        checked from ``clearance`` above ``p`` (below, it is near the ground it starts from)."""
        scene = self.scene
        if scene.why_not(p, name) is None:
            return p[None]
        h = float(p @ scene.axis)
        t = max(0.0, (scene.floor - h) if scene.floor is not None else 0.0)
        top_h = scene.ceiling if scene.ceiling is not None else h + t + 4 * scene.mesh.bounding_sphere[1] + 10 * \
            scene.clearance
        while scene.why_not(p + t * scene.axis, name) is not None and h + t <= top_h:
            t += 0.25 * scene.clearance
        top = p + t * scene.axis
        reason = scene.why_not(top, f"the climb from {name}")
        if reason is not None:
            raise FlightError(f"cannot take off from {name}: {reason}")
        low = p + min(scene.clearance, t) * scene.axis
        d = scene.distance(low, top) if t > scene.clearance else math.inf
        if d < scene.clearance:
            raise FlightError(f"cannot take off from {name}: the vertical climb passes {d:.4g} mesh units from the "
                              f"surface, nearer than min_clearance {scene.clearance:g}")
        return np.stack([p, top])

    def _free(self, p: np.ndarray, name: str) -> np.ndarray:
        why = self.scene.why_not(p, name)
        if why is not None:
            raise FlightError(why)
        return p[None]

    def _graph(self, nodes: np.ndarray, direct: np.ndarray):
        """All-pairs shortest paths over the roadmap with ``nodes`` joined to it: (n, n + m) distances
        from each node, (n, n + m) predecessors, and the (n + m, 3) graph's points (nodes, then milestones)."""
        from scipy.sparse import coo_matrix
        from scipy.sparse.csgraph import dijkstra
        from scipy.spatial import cKDTree

        lo, hi = self.scene.box(nodes)
        verts, edges = roadmap(self.scene, lo, hi)
        self.milestones = len(verts)
        n, m = len(nodes), len(verts)
        rows, cols = [edges[:, 0] + n], [edges[:, 1] + n]
        if m:
            tree = cKDTree(verts)
            _, near = tree.query(nodes, k=min(JOIN_NEIGHBOURS, m))
            near = np.asarray(near).reshape(n, -1)
            for i in range(n):
                for v in near[i]:
                    if self.scene.segment_free(nodes[i], verts[v]):
                        rows.append(np.array([i]))
                        cols.append(np.array([n + v]))
        i, j = np.nonzero(np.triu(direct, 1))
        rows.append(i)
        cols.append(j)
        r, c = np.concatenate(rows), np.concatenate(cols)
        allp = np.vstack([nodes, verts])
        w = np.linalg.norm(allp[r] - allp[c], axis=1) + 1e-300
        g = coo_matrix((w, (r, c)), shape=(n + m, n + m)).tocsr()
        dist, pred = dijkstra(g, directed=False, indices=np.arange(n), return_predecessors=True)
        return dist, pred, allp

    def _through(self, i: int, j: int, pred: np.ndarray, allp: np.ndarray) -> np.ndarray:
        seq = [j]
        while seq[-1] != i:
            seq.append(int(pred[i, seq[-1]]))
        return self._shortcut(allp[seq[::-1]])

    def _shortcut(self, pts: np.ndarray) -> np.ndarray:
        """OMPL's path simplifier on the polyline ``pts``; the simplified path is checked again."""
        from ompl import geometric as og

        lo, hi = self.scene.box(pts)
        sp = _Space(self.scene, lo, hi)
        path = sp.path(pts)
        og.PathSimplifier(sp.si).simplifyMax(path)
        out = sp.points(path)
        out[0], out[-1] = pts[0], pts[-1]
        return out if self._verified(out) else pts

    def _verified(self, path: np.ndarray) -> bool:
        return all(self.scene.segment_free(a, b) for a, b in zip(path[:-1], path[1:], strict=True))

    def _rrt(self, a: np.ndarray, b: np.ndarray, name_a: str, name_b: str) -> np.ndarray:
        from ompl import geometric as og

        lo, hi = self.scene.box(np.stack([a, b]))
        sp = _Space(self.scene, lo, hi)
        setup = og.SimpleSetup(sp.si)
        setup.setStartAndGoalStates(sp.state(a), sp.state(b))
        setup.setPlanner(og.RRTConnect(sp.si))
        solved = setup.solve(LEG_SECONDS)
        if not (solved and setup.haveExactSolutionPath()):
            raise FlightError(f"no leg from {name_a} to {name_b} keeps min_clearance {self.scene.clearance:g} "
                              f"from the surface{self._limits()}: the roadmap does not join them and "
                              f"RRT-Connect found no path in {LEG_SECONDS:g} s")
        setup.simplifySolution()
        out = sp.points(setup.getSolutionPath())
        out[0], out[-1] = a, b
        if not self._verified(out):
            raise FlightError(f"no verified leg from {name_a} to {name_b}")
        return out

    def _limits(self) -> str:
        s = self.scene
        parts = ([f"above the floor {s.floor:g}"] if s.floor is not None else []) + \
                ([f"below the ceiling {s.ceiling:g}"] if s.ceiling is not None else [])
        return f" and stays {' and '.join(parts)}" if parts else ""


def _join(*parts: np.ndarray) -> np.ndarray:
    """One polyline from consecutive pieces that share their joining points."""
    out = [parts[0]]
    for p in parts[1:]:
        out.append(p[1:] if len(out[-1]) and len(p) and np.array_equal(out[-1][-1], p[0]) else p)
    return np.vstack(out)


def _length(path: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(path, axis=0), axis=1).sum()) if len(path) > 1 else 0.0


def flown(leg: dict, climbs: bool) -> np.ndarray:
    """(k, 3) a tour leg's path without the vertical climb from, or descent to, the take-off point
    (when the take-off ``climbs``), which is near the ground it stands on."""
    path = np.asarray(leg["path"], float)
    return path[int(climbs and leg["from"] == "start"):len(path) - int(climbs and leg["to"] == "start")]


def least_clearance(scene: Scene, path) -> float:
    """Exact least distance from the polyline ``path`` (k, 3) to the scene's mesh (inf without a segment)."""
    path = np.asarray(path, float)
    return min((scene.distance(a, b) for a, b in zip(path[:-1], path[1:], strict=True)), default=math.inf)
