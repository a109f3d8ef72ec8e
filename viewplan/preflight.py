"""Preflight check of a mission file, ours or anyone's: fly it kinematically as its autopilot or app
would, and measure how near it comes to the object and the ground and where it takes its photos.

Read: MAVLink (``QGC WPL 110``), a QGroundControl ``.plan``, a Litchi mission CSV and a DJI WPML
``.kmz``. The model (docs/flights.md says what each obeys):

- MAVLink and ``.plan``: a vertical take-off (NAV_TAKEOFF), straight legs to each NAV_WAYPOINT, its
  hold (param1) and NAV_DELAY; the heading on arrival is the waypoint's yaw (param4) on PX4, the
  direction of travel on ArduPilot (which ignores it) until a CONDITION_YAW; the gimbal's pitch from
  DO_GIMBAL_MANAGER_PITCHYAW or DO_MOUNT_CONTROL; a photo at IMAGE_START_CAPTURE (not before
  ArduPilot 4.4) or DO_DIGICAM_CONTROL; RTL climbs to the return altitude, flies home and descends;
  NAV_LAND descends.
- Litchi: a vertical climb at the take-off point to the first waypoint's altitude, straight legs;
  the heading is the direction of travel unless a rotate-aircraft action sets it (the CSV cannot
  say which heading mode the app flies), a tilt-gimbal action sets the pitch, stay actions wait; the
  end is a return home at the return altitude.
- WPML: a vertical climb to ``takeOffSecurityHeight`` (or the first waypoint's height), straight
  legs, the waypoint's heading angle where its heading mode sets one, the gimbalRotate, rotateYaw,
  hover and takePhoto actions, and ``goHome`` at the end.

The flown path is checked exactly (FCL's segment distance, :class:`viewplan.motion.Scene`); the
vertical climb and descent at the take-off point are exempt from the ground limit, and from the
clearance within the clearance's height of the take-off point.
"""

from __future__ import annotations

import csv
import json
import math
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import waypoints as vw
from .errors import InvalidInputError

DO_MOUNT_CONTROL = 205
#: Return altitude (metres above take-off) where the mission does not give one: ArduPilot's RTL_ALT,
#: PX4's RTL_RETURN_ALT, DJI's default return-to-home height.
RTL_ALT_M = {"ardupilot": 15.0, "ardupilot-4.3": 15.0, "px4": 60.0, "litchi": 30.0, "wpml": 30.0}
#: Seconds the aircraft, its heading and its gimbal must be still before a photo for its pose to count.
SETTLE_S = 1.0


def geodetic_to_enu(lla: np.ndarray, origin) -> np.ndarray:
    """(n, 3) lat, lon (deg), alt (m) -> (n, 3) east/north/up metres about ``origin`` (lat, lon, alt)."""
    def ecef(lat, lon, h):
        n = vw._A / np.sqrt(1 - vw._E2 * np.sin(lat) ** 2)
        return np.stack([(n + h) * np.cos(lat) * np.cos(lon), (n + h) * np.cos(lat) * np.sin(lon),
                         (n * (1 - vw._E2) + h) * np.sin(lat)], axis=-1)

    lla = np.atleast_2d(np.asarray(lla, float))
    lat0, lon0 = np.radians(origin[0]), np.radians(origin[1])
    d = ecef(np.radians(lla[:, 0]), np.radians(lla[:, 1]), lla[:, 2]) - ecef(lat0, lon0, origin[2])
    sl, cl, so, co = np.sin(lat0), np.cos(lat0), np.sin(lon0), np.cos(lon0)
    rot = np.array([[-so, co, 0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])  # rows: E, N, U
    return d @ rot.T


@dataclass
class Flight:
    """A mission flown: the path (positions in metres east/north/up of home, in order), which of its
    segments are the take-off climb or the landing (exempt from the ground limit), and the photos."""

    points: list = field(default_factory=list)
    exempt: list = field(default_factory=list)  # per segment
    photos: list = field(default_factory=list)  # {"position", "heading_deg", "pitch_deg", "still_s"}
    notes: list = field(default_factory=list)
    heading: float | None = None
    pitch: float = 0.0
    still_since: float = 0.0
    t: float = 0.0
    speed: float = vw.SPEED_MS
    home: list | None = None  # lat, lon, alt AMSL, where the file names it (MAVLink, .plan)
    source: object = None  # Litchi's rows or WPML's document, flown once the take-off point is known
    rtl: float = 0.0  # return altitude, metres above take-off

    def move(self, to, exempt: bool = False, face_travel: bool = True) -> None:
        to = np.asarray(to, float)
        here = self.points[-1]
        step = to - here
        if np.linalg.norm(step) < 1e-9:
            return
        self.points.append(to)
        self.exempt.append(exempt)
        self.t += float(np.linalg.norm(step)) / self.speed
        self.still_since = self.t
        if face_travel and math.hypot(step[0], step[1]) > 1e-6:
            self.heading = math.degrees(math.atan2(step[0], step[1])) % 360.0

    def wait(self, seconds: float) -> None:
        self.t += max(0.0, float(seconds))

    def turn(self, heading=None, pitch=None) -> None:
        if heading is not None:
            self.heading = float(heading) % 360.0
        if pitch is not None:
            self.pitch = float(pitch)
        self.still_since = self.t

    def photo(self) -> None:
        self.photos.append({"position": self.points[-1].tolist(), "heading_deg": self.heading,
                            "pitch_deg": self.pitch, "still_s": self.t - self.still_since})

    def go_home(self, alt: float, land: bool = True) -> None:
        """RTL: climb to ``alt`` if lower, straight to above home, then down."""
        here = self.points[-1]
        self.move((here[0], here[1], max(here[2], alt)))
        self.move((0.0, 0.0, max(here[2], alt)))
        if land:
            self.move((0.0, 0.0, 0.0), exempt=True)


def read(path, origin, autopilot: str = "px4", rtl_alt_m: float | None = None) -> tuple[str, Flight]:
    """The format of mission file ``path`` and the :class:`Flight` it flies (home at the origin of
    the returned positions; ``origin`` the geo-reference lat, lon, alt of the mesh's (0, 0, 0)).

    Raises
    ------
    InvalidInputError
        A file of no known mission format (``mission``).
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise InvalidInputError(f"cannot read {path}: {exc.strerror or exc.__class__.__name__}", "mission") from None
    if raw[:2] == b"PK":
        return "wpml", _wpml(path, rtl_alt_m)
    text = raw.decode("utf-8", errors="replace")
    if text.startswith("QGC WPL 110"):
        return "mavlink", _mavlink(_wpl_items(text), autopilot, rtl_alt_m)
    if text.lstrip().startswith("{"):
        try:
            doc = json.loads(text)
            items = doc["mission"]["items"]
            home = doc["mission"]["plannedHomePosition"]
            rows = [(it["command"], [math.nan if x is None else float(x) for x in it["params"]]) for it in items]
        except (ValueError, KeyError, TypeError):
            raise InvalidInputError(f"{path} is not a QGroundControl .plan", "mission") from None
        return "qgc", _mavlink([(vw.NAV_WAYPOINT, [0, 0, 0, 0, *home])] + rows, autopilot, rtl_alt_m)
    if text.startswith("latitude,longitude,altitude(m)"):
        return "litchi", _litchi(text, rtl_alt_m)
    raise InvalidInputError(f"{path} is no mission this reads (QGC WPL 110, a .plan, a Litchi CSV, a WPML .kmz)",
                            "mission")


def _wpl_items(text: str) -> list[tuple[int, list[float]]]:
    items = []
    for n, line in enumerate(text.splitlines()[1:], start=2):
        if not line.strip() or line.startswith("#"):
            continue
        cols = line.split()
        try:
            items.append((int(cols[3]), [float(x) for x in cols[4:11]]))
        except (IndexError, ValueError):
            raise InvalidInputError(f"line {n} is not a QGC WPL 110 item", "mission") from None
    return items


class _Geo:
    """Positions of one mission relative to its home (lat, lon, alt AMSL or above take-off)."""

    def __init__(self, home):
        self.home = np.asarray(home, float)

    def enu(self, lat, lon, rel_alt) -> np.ndarray:
        e = geodetic_to_enu([[lat, lon, self.home[2]]], self.home)[0]
        return np.array([e[0], e[1], rel_alt])


def _mavlink(items, autopilot: str, rtl_alt_m) -> Flight:
    if not items:
        raise InvalidInputError("the mission has no items", "mission")
    home = items[0][1][4:7]
    geo = _Geo(home)
    f = Flight(points=[np.zeros(3)], home=list(home))
    px4 = autopilot == "px4"
    rtl = RTL_ALT_M[autopilot] if rtl_alt_m is None else rtl_alt_m
    for cmd, p in items[1:]:
        if cmd == vw.NAV_TAKEOFF:
            f.move((0.0, 0.0, p[6]), exempt=True, face_travel=False)
        elif cmd == vw.NAV_WAYPOINT:
            f.move(geo.enu(p[4], p[5], p[6]))
            if px4 and math.isfinite(p[3]):
                f.turn(heading=p[3])
            f.wait(p[0])
        elif cmd == vw.NAV_DELAY:
            f.wait(p[0])
        elif cmd == vw.CONDITION_YAW:
            if px4:
                f.notes.append("vw.CONDITION_YAW: PX4 ignores it in a mission")
            else:
                f.turn(heading=p[0] if p[3] == 0 else (f.heading or 0.0) + p[0] * (-1 if p[2] < 0 else 1))
        elif cmd in (vw.GIMBAL_PITCHYAW, DO_MOUNT_CONTROL):
            f.turn(pitch=p[0])
        elif cmd == vw.IMAGE_START_CAPTURE:
            if autopilot == "ardupilot-4.3":
                f.notes.append("vw.IMAGE_START_CAPTURE: ArduPilot takes no photo for it before 4.4")
            else:
                f.photo()
        elif cmd == vw.DO_DIGICAM_CONTROL:
            if p[4] == 1:
                f.photo()
        elif cmd == vw.NAV_RTL:
            f.go_home(rtl)
        elif cmd == vw.NAV_LAND:
            here = f.points[-1]
            if p[4] or p[5]:
                f.move(geo.enu(p[4], p[5], here[2]))
            f.move((f.points[-1][0], f.points[-1][1], 0.0), exempt=True)
        elif cmd == 178:  # DO_CHANGE_SPEED
            f.speed = p[1] if p[1] > 0 else f.speed
    return f


def _litchi(text: str, rtl_alt_m) -> Flight:
    rows = list(csv.DictReader(text.splitlines()))
    if not rows:
        raise InvalidInputError("the Litchi mission has no waypoints", "mission")
    return Flight(points=[np.zeros(3)], source=rows, rtl=RTL_ALT_M["litchi"] if rtl_alt_m is None else rtl_alt_m)


def _wpml(path: Path, rtl_alt_m) -> Flight:
    import xml.etree.ElementTree as ET

    try:
        with zipfile.ZipFile(path) as z:
            root = ET.fromstring(z.read("wpmz/waylines.wpml"))
    except (zipfile.BadZipFile, KeyError, ET.ParseError):
        raise InvalidInputError(f"{path} is not a DJI WPML .kmz (wpmz/waylines.wpml)", "mission") from None
    return Flight(points=[np.zeros(3)], source=root, rtl=RTL_ALT_M["wpml"] if rtl_alt_m is None else rtl_alt_m)


def _fly_relative(fmt: str, f: Flight, home_lla) -> None:
    """Litchi and WPML hold positions relative to a take-off point they do not name: fly them from
    ``home_lla`` (lat, lon, alt)."""
    geo = _Geo(home_lla)
    if fmt == "litchi":
        rows = f.source
        first = float(rows[0]["altitude(m)"])
        f.move((0.0, 0.0, first), exempt=True, face_travel=False)
        for r in rows:
            f.speed = float(r.get("speed(m/s)") or 0) or vw.SPEED_MS
            f.move(geo.enu(float(r["latitude"]), float(r["longitude"]), float(r["altitude(m)"])))
            for k in range(1, 16):
                kind, param = int(float(r[f"actiontype{k}"])), float(r[f"actionparam{k}"])
                if kind == 4:
                    f.turn(heading=param)
                elif kind == 5:
                    f.turn(pitch=param)
                elif kind == 0:
                    f.wait(param / 1000.0)
                elif kind == 1:
                    f.photo()
        f.go_home(f.rtl)
        return
    ns = {"kml": "http://www.opengis.net/kml/2.2", "wpml": vw.WPML_NS}
    root = f.source
    marks = root.findall("kml:Document/kml:Folder/kml:Placemark", ns)
    heights = [float(m.findtext("wpml:executeHeight", namespaces=ns)) for m in marks]
    secure = float(root.findtext(".//wpml:takeOffSecurityHeight", default="0", namespaces=ns))
    f.move((0.0, 0.0, max(secure, heights[0] if heights else 0.0)), exempt=True, face_travel=False)
    for m, h in zip(marks, heights, strict=True):
        lon, lat = (float(x) for x in m.findtext("kml:Point/kml:coordinates", namespaces=ns).split(",")[:2])
        f.move(geo.enu(lat, lon, h))
        mode = m.findtext("wpml:waypointHeadingParam/wpml:waypointHeadingMode", namespaces=ns)
        if mode in ("smoothTransition", "fixed"):
            f.turn(heading=float(m.findtext("wpml:waypointHeadingParam/wpml:waypointHeadingAngle", namespaces=ns)))
        for a in m.findall("wpml:actionGroup/wpml:action", ns):
            func, par = a.findtext("wpml:actionActuatorFunc", namespaces=ns), a.find("wpml:actionActuatorFuncParam", ns)
            if func == "gimbalRotate":
                f.turn(pitch=float(par.findtext("wpml:gimbalPitchRotateAngle", namespaces=ns)))
            elif func == "rotateYaw":
                f.turn(heading=float(par.findtext("wpml:aircraftHeading", namespaces=ns)))
            elif func == "hover":
                f.wait(float(par.findtext("wpml:hoverTime", namespaces=ns)))
            elif func == "takePhoto":
                f.photo()
    f.go_home(f.rtl)


def check(mission, mesh, origin, axes: str = "ENU", unit_m: float = 1.0, clearance: float | None = None,
          ground: float | None = None, min_altitude: float = 0.0, plan: dict | None = None,
          autopilot: str = "px4", takeoff=None, rtl_alt_m: float | None = None, settle_s: float = SETTLE_S) -> dict:
    """Fly ``mission`` (a file) and check it against ``mesh`` (mesh units, ``axes`` and ``unit_m``
    metres per unit, geo-referenced by ``origin``).

    ``clearance``, ``ground`` (height along up, mesh units), ``min_altitude`` and ``takeoff`` (the
    take-off point of a Litchi or WPML mission, mesh units) default to ``plan``'s (its flight
    scene and ``tour_start``). With ``plan`` each planned view must be photographed at its position
    (within a thousandth of the object's radius) with its heading and gimbal pitch within 1 degree,
    still for ``settle_s``.

    Returns ``{"format", "autopilot", "safe", "problems", "lowest_clearance", "lowest_above_floor",
    "length_m", "photos", "views_photographed"}`` (distances in mesh units).
    """
    from .motion import Scene

    origin = vw.parse_origin(origin)
    m = vw.axes_matrix(axes)
    up = m[2]
    fs = (plan or {}).get("flight_scene") or {}
    sc = (plan or {}).get("scene") or {}
    clearance = clearance if clearance is not None else fs.get("clearance")
    if clearance is None or not clearance > 0:
        raise InvalidInputError("give the clearance to keep from the object (or a plan that has one)", "min_clearance")
    if ground is None and sc.get("ground") is not None:
        ground, min_altitude = float(sc["ground"]), float(sc.get("min_altitude", 0.0))
    fmt, f = read(mission, origin, autopilot, rtl_alt_m)

    def to_mesh(enu):
        return (np.asarray(enu, float) @ m) / unit_m  # m is orthonormal: its transpose inverts it

    if fmt in ("litchi", "wpml"):
        start = takeoff if takeoff is not None else (plan or {}).get("tour_start")
        if start is None:
            raise InvalidInputError(f"a {fmt} mission's positions are relative to its take-off point: give it "
                                    "(or a plan with a tour_start)", "takeoff")
        enu0 = m @ np.asarray(start, float) * unit_m
        _fly_relative(fmt, f, vw.enu_to_geodetic(enu0[None], origin)[0])
        home_enu = enu0
    else:
        home_enu = geodetic_to_enu([f.home], origin)[0]
    pts = np.array([to_mesh(home_enu + p) for p in f.points])
    scene = Scene(mesh, float(clearance), tuple(float(x) for x in up))
    problems = list(dict.fromkeys(f.notes))
    lowest, where = math.inf, None
    for k, (a, b) in enumerate(zip(pts[:-1], pts[1:], strict=True)):
        if f.exempt[k]:  # the vertical climb or descent at the take-off point: from a clearance above it
            lo, hi = (a, b) if a @ up < b @ up else (b, a)
            if float((hi - lo) @ up) <= clearance:
                continue
            a, b = lo + clearance * up, hi
        d = scene.distance(a, b)
        if d < lowest:
            lowest, where = d, k
    if lowest < clearance * (1 - 1e-6):
        problems.append(f"segment {where} of the flown path passes {lowest:.4g} mesh units from the surface "
                        f"(clearance {clearance:g})")
    above = None
    if ground is not None:
        floor = ground + min_altitude
        flown = [pts[k + 1] for k in range(len(pts) - 1) if not f.exempt[k]] + \
                [pts[k] for k in range(len(pts) - 1) if not f.exempt[k]]
        above = float(min((p @ up for p in flown), default=math.inf) - floor)
        if above < -1e-6:
            problems.append(f"the flown path goes {-above:.4g} mesh units below the floor (the ground plus "
                            "min_altitude)")
    photos = [{**p, "position": to_mesh(home_enu + np.asarray(p["position"])).tolist()} for p in f.photos]
    matched = _match(plan, photos, axes, settle_s, problems) if plan else None
    length = float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()) * unit_m
    return {"format": fmt, "autopilot": autopilot if fmt in ("mavlink", "qgc") else fmt, "safe": not problems,
            "problems": problems, "lowest_clearance": lowest, "lowest_above_floor": above, "length_m": length,
            "photos": photos, "views_photographed": matched}


def _match(plan: dict, photos: list[dict], axes: str, settle_s: float, problems: list) -> int:
    """Planned views photographed at their pose; each miss is added to ``problems``."""
    radius = float((plan.get("object") or {}).get("radius", 1.0))
    tol = 1e-3 * radius
    done = 0
    for w in vw.waypoints(plan, axes):
        if w["kind"] != "view":
            continue
        near = [p for p in photos if np.linalg.norm(np.subtract(p["position"], w["position"])) <= tol]
        ok = [p for p in near if p["heading_deg"] is not None and _angle(p["heading_deg"], w["heading_deg"]) <= 1.0
              and abs(p["pitch_deg"] - w["pitch_deg"]) <= 1.0 and p["still_s"] >= settle_s - 1e-9]
        if ok:
            done += 1
        elif near:
            p = near[0]
            problems.append(f"view {w['view']}: photographed with heading {p['heading_deg']} and pitch "
                            f"{p['pitch_deg']:.2f} after {p['still_s']:.2f} s still, planned {w['heading_deg']:.2f} "
                            f"and {w['pitch_deg']:.2f}")
        else:
            problems.append(f"view {w['view']}: no photo within {tol:.3g} mesh units of it")
    return done


def _angle(a: float, b: float) -> float:
    return abs((a - b + 180.0) % 360.0 - 180.0)
