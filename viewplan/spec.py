"""``JobSpec``: everything one planning job needs, with every default in one place.

The CLI flags (:func:`viewplan.cli`), the gRPC ``JobSpec`` message (``proto/viewplan/v1``) and the
Python API are derived from or checked against these fields (``tests/test_pipeline.py`` fails when
they disagree). Add a new option here, then read it in :func:`viewplan.pipeline.run`.
"""

from __future__ import annotations

import math
from dataclasses import MISSING, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

from . import registry
from .cameras import (
    DEFAULT_HEIGHT,
    DEFAULT_WIDTH,
    DEFAULT_YFOV_DEG,
    MAX_COORD,
    MAX_IMAGE_SIDE,
    MAX_YFOV_DEG,
    MIN_YFOV_DEG,
)
from .checks import check_pair_views, check_triangulation_angle, is_finite, is_int
from .errors import InvalidInputError
from .optics import parse_camera
from .rules import Settings
from .scene import UP_CHOICES

#: An upper bound on training episodes a job may ask for (the paper trains 100K).
MAX_EPISODES = 10_000_000
STARTS = ("rollout", "value")
PROTOCOLS = ("product", "paper")


def _opt(default, help: str, unit: str = "", flag: str | None = None):
    return field(default=default, metadata={"help": help, "unit": unit, "flag": flag})


@dataclass(frozen=True)
class JobSpec:
    """One planning job: mesh -> cameras -> visibility -> plan.

    Every field has a default (documented beside it, with its unit); ``JobSpec(mesh="part.ply")``
    plans with greedy at RCC 1.0 on 100 sphere cameras.
    """

    #: Mesh file (.obj .ply .stl .off .glb .gltf), a visibility ``.npz`` (docs/formats.md), or a
    #: :class:`viewplan.mesh.Mesh`.
    mesh: Any = _opt(None, "mesh file or visibility .npz")
    #: ``sphere:N`` | ``hemisphere:N`` | ``surface:N``, a camera JSON file, a camera JSON document
    #: (dict, docs/formats.md) or a :class:`viewplan.cameras.Cameras`.
    cameras: Any = _opt("sphere:100", "sphere:N | hemisphere:N | surface:N | cameras.json")
    width: int = _opt(DEFAULT_WIDTH, "image width", "pixels")
    height: int = _opt(DEFAULT_HEIGHT, "image height", "pixels")
    yfov_deg: float = _opt(DEFAULT_YFOV_DEG, "vertical field of view", "degrees", flag="--yfov")
    #: ``surface``: a face is seen when it owns ``min_pixels`` pixels or its centroid is in view and
    #: unoccluded; ``pixels``: the paper's ID-buffer rule alone (docs/planning.md).
    visibility: str = _opt("surface", "what counts as seen: surface | pixels")
    min_pixels: int = _opt(1, "pixels a face needs to count as seen by the ID-buffer rule", "pixels")
    max_range: float | None = _opt(None, "max camera-to-face distance (unset: no limit)", "mesh units")
    max_incidence_deg: float | None = _opt(None, "max angle between view ray and face normal (unset: no limit)",
                                           "degrees", flag="--max-incidence")
    min_resolution: float | None = _opt(None, "min imaging resolution along the surface (unset: no limit)",
                                        "pixels per mesh unit")
    #: A physical camera, ``SENSOR_MM,FOCAL_MM,WIDTH_PX,HEIGHT_PX`` or a preset (``phantom4pro``,
    #: ``mavic3``): it sets ``yfov_deg`` and the rendered ``height`` (its aspect at ``width``).
    camera: str | None = _opt(None, "physical camera: SENSOR_MM,FOCAL_MM,WIDTH_PX,HEIGHT_PX or phantom4pro | mavic3 "
                              "(sets the field of view and aspect)")
    #: A face counts as seen only where the camera resolves it this finely (needs ``camera``).
    gsd_mm: float | None = _opt(None, "target ground sample distance along the surface (unset: no limit)",
                                "mm per pixel", flag="--gsd")
    metres_per_unit: float = _opt(1.0, "metres per mesh unit (for --gsd)", "metres", flag="--unit")
    #: Which way is up: ``auto`` takes the file's convention (+y for .gltf .glb .obj, else +z); the
    #: plan's ``scene`` says which (docs/flights.md).
    up: str = _opt("auto", "up axis: auto | +x | -x | +y | -y | +z | -z")
    #: ``auto``: the mesh's lowest point along up; a number: the ground's height along up. With a
    #: ground, candidates below ``min_altitude`` above it or outside ``gimbal_pitch`` are dropped
    #: before rendering, and the plan's ``scene`` counts them.
    ground: Any = _opt(None, "ground: auto (the mesh's lowest point) or a height along up (unset: no ground)",
                       "mesh units")
    min_altitude: float = _opt(0.0, "least height of a camera above the ground", "mesh units")
    #: Unset: -90,30 (common drone gimbals) once a ground is set, else no limit.
    gimbal_pitch: tuple | None = _opt(None, "camera pitch range MIN,MAX above the horizon (unset: -90,30 with a "
                                      "ground, else any)", "degrees")
    #: Candidates nearer the surface than this are dropped before rendering (an exact closest-point
    #: query); a tour's legs keep it (viewplan.motion), each reporting its nearest approach.
    min_clearance: float | None = _opt(None, "least distance of a camera from the surface (unset: none)",
                                       "mesh units")
    #: A tour's legs stay at most this high above the ground (needs a ground; unset: no ceiling).
    max_altitude: float | None = _opt(None, "most height of a flight above the ground (unset: none)", "mesh units")
    #: Rendering processes, one GL context each; ``None``: all cores. The result is the same for any value.
    jobs: int | None = _opt(None, "rendering processes (unset: all cores)")
    method: str = _opt("greedy", "planning method (README: Methods)")
    rcc: float = _opt(1.0, "relative coverage criterion in (0, 1]", "fraction of coverable area")
    #: The exact solver stops at it with its best plan and bound; the agents stop training at it
    #: and plan with what they learned (the plan records the episodes done).
    time_limit: float = _opt(registry.TIME_LIMIT_S, "time limit of planning: exact, best, the agents' training",
                             "seconds")
    #: Training episodes of the learning agents; ``None``: the agent default (the paper's 100,000).
    episodes: int | None = _opt(None, "training episodes of the agents (unset: 100000)")
    seed: int = _opt(0, "random seed of the agents")
    start: str = _opt("rollout", "agents' start view: best rollout over all starts, or the paper's highest value")
    #: ``product``: the best of the policy (rolled out from every start), the best training episode
    #: and greedy, never worse than greedy; ``paper``: the trained policy alone from the start of
    #: highest estimated value (section 4.2), ``start`` ignored.
    protocol: str = _opt("product", "agents' plan: product (never worse than greedy) or paper (policy alone)")
    model: str | None = _opt(None, "load an agent model (.npz)")
    prune: bool = _opt(False, "drop views whose removal keeps the RCC")
    #: A face counts once this many selected views see it (photogrammetry: 2); greedy, exact and
    #: best only. Faces seen by fewer candidates need all of them (the plan's trace counts them).
    views_per_face: int = _opt(1, "views each face needs (greedy, exact, best)")
    #: With ``views_per_face`` >= 2, two of a face's views must meet at the face at an angle in this
    #: range (photogrammetry: 5-15 degrees); faces no two candidates triangulate cannot be covered,
    #: and coverage is of the others (the plan's trace counts them).
    triangulation_angle: tuple | None = _opt(None, "angle MIN,MAX between two of a face's views, at the face "
                                             "(unset: any)", "degrees")
    #: ``best``: states kept per depth by its beam search over λ sequences.
    beam_width: int = _opt(registry.BEAM_WIDTH, "beam width of --method best's search over λ sequences")
    #: Order the selected views into a short tour (docs/flights.md); implied by ``tour_start`` and
    #: ``max_flight_length``.
    tour: bool = _opt(False, "order the views into a short tour over the camera positions")
    #: Take-off point (x, y, z); ``None``: the first view's position.
    tour_start: tuple | None = _opt(None, "take-off point x,y,z (unset: the first view)", "mesh units")
    tour_closed: bool = _opt(True, "return to the start at the end of the tour")
    #: Legs keep out of the mesh's bounding sphere grown by this much (negative shrinks it).
    tour_margin: float = _opt(0.0, "safety margin added to the object's bounding-sphere radius", "mesh units")
    #: Split the tour into the fewest closed flights from the start, each at most this long.
    max_flight_length: float | None = _opt(None, "longest flight, start to start (unset: one flight)",
                                           "mesh units")
    #: Flight apps cap a mission's waypoints (DJI Fly: 99): flights of at most this many views and
    #: detour points; implies ``tour``.
    max_waypoints: int | None = _opt(None, "most waypoints in one flight (unset: no limit)")
    #: Stop after the visibility matrix (no plan).
    visibility_only: bool = _opt(False, "compute the visibility matrix only")
    #: Write the agent's learning-curve and return plots to this folder.
    plots: str | None = _opt(None, "write learning-curve plots to this folder")
    #: Visibility cache folder; ``None``: ``$VIEWPLAN_CACHE_DIR`` or ``~/.cache/viewplan``.
    cache_dir: str | None = _opt(None, "visibility cache folder")

    def __post_init__(self):
        self.validate()

    def validate(self) -> None:
        """Check every field that needs no mesh; raise :class:`InvalidInputError` naming it."""
        if self.camera is not None:
            cam = parse_camera(self.camera)
            if is_int(self.width) and 1 <= self.width <= MAX_IMAGE_SIDE:
                object.__setattr__(self, "height", cam.render_height(self.width))
            object.__setattr__(self, "yfov_deg", cam.yfov_deg)
        if not (is_finite(self.metres_per_unit) and 0 < self.metres_per_unit <= MAX_COORD):
            raise InvalidInputError(f"must be a positive number of metres, got {self.metres_per_unit!r}",
                                    "metres_per_unit")
        if self.gsd_mm is not None:
            if not (is_finite(self.gsd_mm) and 0 < self.gsd_mm <= MAX_COORD):
                raise InvalidInputError(f"must be a positive number of mm per pixel, got {self.gsd_mm!r}", "gsd_mm")
            if self.camera is None:
                raise InvalidInputError("needs camera (the sensor, lens and image size it is measured on)", "gsd_mm")
            if self.min_resolution is not None:
                raise InvalidInputError("give gsd_mm or min_resolution, not both", "gsd_mm")
        for name in ("width", "height"):
            v = getattr(self, name)
            if not (is_int(v) and 1 <= v <= MAX_IMAGE_SIDE):
                raise InvalidInputError(f"must be an integer in [1, {MAX_IMAGE_SIDE}], got {v!r}", name)
        if not (is_finite(self.yfov_deg) and MIN_YFOV_DEG <= self.yfov_deg <= MAX_YFOV_DEG):
            raise InvalidInputError(f"must lie in [{MIN_YFOV_DEG:g}, {MAX_YFOV_DEG:g}] degrees, got {self.yfov_deg!r}",
                                    "yfov_deg")
        self.settings()  # visibility, min_pixels, max_range, max_incidence_deg, min_resolution
        if self.jobs is not None and not (is_int(self.jobs) and self.jobs >= 1):
            raise InvalidInputError(f"must be an integer >= 1 (unset: all cores), got {self.jobs!r}", "jobs")
        if not self.visibility_only:
            method, _ = self.plan_method()
            registry.check_rcc(self.rcc)
        if not (is_finite(self.time_limit) and 0 < self.time_limit < math.inf):
            raise InvalidInputError(f"must be a positive number of seconds, got {self.time_limit!r}", "time_limit")
        if self.episodes is not None and not (is_int(self.episodes) and 0 <= self.episodes <= MAX_EPISODES):
            raise InvalidInputError(f"must be an integer in [0, {MAX_EPISODES}], got {self.episodes!r}", "episodes")
        if not (is_int(self.views_per_face) and 1 <= self.views_per_face <= 64):
            raise InvalidInputError(f"must be an integer in [1, 64], got {self.views_per_face!r}", "views_per_face")
        if not self.visibility_only:
            registry.check_views_per_face(method, self.views_per_face)
        if self.triangulation_angle is not None:
            object.__setattr__(self, "triangulation_angle", check_triangulation_angle(self.triangulation_angle))
            if not self.visibility_only:
                check_pair_views(self.views_per_face)
        if not (is_int(self.beam_width) and 1 <= self.beam_width <= 1024):
            raise InvalidInputError(f"must be an integer in [1, 1024], got {self.beam_width!r}", "beam_width")
        if not (is_int(self.seed) and 0 <= self.seed < 2**63):
            raise InvalidInputError(f"must be an integer in [0, 2**63 - 1], got {self.seed!r}", "seed")
        if self.start not in STARTS:
            raise InvalidInputError(f"must be one of {', '.join(STARTS)}, got {self.start!r}", "start")
        if self.protocol not in PROTOCOLS:
            raise InvalidInputError(f"must be one of {', '.join(PROTOCOLS)}, got {self.protocol!r}", "protocol")

        if self.up not in UP_CHOICES:
            raise InvalidInputError(f"must be one of {', '.join(UP_CHOICES)}, got {self.up!r}", "up")
        if self.ground is not None and self.ground != "auto":
            try:
                height = float(self.ground)
            except (TypeError, ValueError):
                height = math.nan
            if isinstance(self.ground, bool) or not (math.isfinite(height) and abs(height) <= MAX_COORD):
                raise InvalidInputError(f"must be auto or a height within ±1e9 mesh units, got {self.ground!r}",
                                        "ground")
            object.__setattr__(self, "ground", height)
        if not (is_finite(self.min_altitude) and 0 <= self.min_altitude <= MAX_COORD):
            raise InvalidInputError(f"must be a number of mesh units in [0, 1e9], got {self.min_altitude!r}",
                                    "min_altitude")
        if self.max_altitude is not None and not (is_finite(self.max_altitude) and 0 < self.max_altitude <= MAX_COORD):
            raise InvalidInputError(f"must be a positive number of mesh units, got {self.max_altitude!r}",
                                    "max_altitude")
        if self.max_altitude is not None and self.ground is None:
            raise InvalidInputError("a ceiling is a height above the ground: set ground too", "max_altitude")
        if self.max_altitude is not None and self.max_altitude < self.min_altitude:
            raise InvalidInputError(f"must be at least min_altitude {self.min_altitude:g}, got {self.max_altitude:g}",
                                    "max_altitude")
        if self.max_waypoints is not None and not (is_int(self.max_waypoints) and 1 <= self.max_waypoints <= 10**6):
            raise InvalidInputError(f"must be an integer in [1, 1000000], got {self.max_waypoints!r}", "max_waypoints")
        if self.min_clearance is not None and not (is_finite(self.min_clearance)
                                                   and 0 < self.min_clearance <= MAX_COORD):
            raise InvalidInputError(f"must be a positive number of mesh units, got {self.min_clearance!r}",
                                    "min_clearance")
        if self.gimbal_pitch is not None:
            try:
                pitch = tuple(float(x) for x in self.gimbal_pitch)
            except (TypeError, ValueError):
                pitch = ()
            if len(pitch) != 2 or not all(-90 <= x <= 90 for x in pitch) or pitch[0] > pitch[1]:
                raise InvalidInputError("must be MIN,MAX degrees above the horizon, -90 <= MIN <= MAX <= 90",
                                        "gimbal_pitch")
            object.__setattr__(self, "gimbal_pitch", pitch)
        if self.tour_start is not None:
            try:
                point = tuple(float(x) for x in self.tour_start)
            except (TypeError, ValueError):
                point = ()
            if len(point) != 3 or not all(math.isfinite(x) and abs(x) <= MAX_COORD for x in point):
                raise InvalidInputError("must be three finite numbers x,y,z within ±1e9 mesh units",
                                        "tour_start")
            object.__setattr__(self, "tour_start", point)
        if not (is_finite(self.tour_margin) and abs(self.tour_margin) <= MAX_COORD):
            raise InvalidInputError(f"must be a number of mesh units within ±1e9, got {self.tour_margin!r}",
                                    "tour_margin")
        if self.max_flight_length is not None and not (is_finite(self.max_flight_length)
                                                       and 0 < self.max_flight_length <= MAX_COORD):
            raise InvalidInputError(f"must be a positive number of mesh units, at most 1e9, "
                                    f"got {self.max_flight_length!r}", "max_flight_length")

    @property
    def wants_tour(self) -> bool:
        return self.tour or self.tour_start is not None or self.max_flight_length is not None \
            or self.max_waypoints is not None

    def plan_method(self) -> tuple[registry.Method, float | None]:
        """The registry entry of ``method`` and its argument (``lambda-greedy:0.5`` -> 0.5)."""
        return registry.parse(self.method)

    def settings(self) -> Settings:
        """The :class:`viewplan.rules.Settings` of this job; a ``gsd_mm`` target is its resolution rule
        at the rendered size."""
        resolution = self.min_resolution
        if self.gsd_mm is not None:
            resolution = parse_camera(self.camera).min_resolution(self.gsd_mm, self.metres_per_unit, self.height)
        return Settings(self.min_pixels, self.max_range, self.max_incidence_deg, self.visibility, resolution)

    def replace(self, **changes) -> JobSpec:
        return replace(self, **changes)

    def to_dict(self) -> dict:
        """JSON-able fields (``mesh`` and ``cameras`` must then be paths, specs or JSON documents); a
        camera document is the spec's own, not a copy (it can hold 100,000 cameras)."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        if isinstance(d["mesh"], Path):
            d["mesh"] = str(d["mesh"])
        return d

    @classmethod
    def from_dict(cls, d: dict) -> JobSpec:
        """Inverse of :meth:`to_dict`; unknown keys are an error, missing ones take their defaults."""
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise InvalidInputError(f"unknown fields {sorted(unknown)}", "spec")
        return cls(**d)


def _document_fields(cls) -> None:
    """Append every field's help, unit and default to the class docstring, so ``help(JobSpec)`` shows them."""
    lines = ["", "Parameters", "----------"]
    for f in fields(cls):
        unit = f"; unit: {f.metadata['unit']}" if f.metadata.get("unit") else ""
        lines += [f"{f.name} : default {f.default!r}{unit}", f"    {f.metadata['help']}"]
    cls.__doc__ = cls.__doc__.rstrip() + "\n" + "\n".join(f"    {line}" if line else "" for line in lines) + "\n"


_document_fields(JobSpec)


def spec_from_args(args, **fixed) -> JobSpec:
    """The spec of a parsed command line (an ``argparse.Namespace``): every spec field it has, plus ``fixed``."""
    values = {f.name: getattr(args, f.name) for f in fields(JobSpec) if hasattr(args, f.name)}
    return JobSpec(**{**values, **fixed})


def defaults() -> dict:
    """Field name -> default value, the one table every entry point reads."""
    return {f.name: f.default for f in fields(JobSpec) if f.default is not MISSING}
