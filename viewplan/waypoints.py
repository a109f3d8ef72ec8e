"""Waypoint export of a plan (``viewplan plan --json`` output): CSV, JSON, KML, MAVLink, glTF.

Frame (docs/flights.md): positions are in the mesh's units and axes. ``axes`` names what the mesh's
x, y and z axes point to, one letter each from E/W, N/S, U/D (default ``ENU``: x east, y north, z up;
a Y-up glTF model is ``EUS``). Heading is degrees clockwise from north in [0, 360); gimbal pitch is
degrees above the horizon (-90: straight down). Geo formats (KML, MAVLink) also need ``origin``:
latitude and longitude (degrees, WGS84) and altitude (metres above mean sea level) of the mesh's
point (0, 0, 0), and ``unit_m``, metres per mesh unit.
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np

from .errors import InvalidInputError
from .optics import GIMBAL_PITCH_DEG

FORMATS = ("csv", "json", "kml", "mavlink", "qgc", "litchi", "wpml", "gltf", "transforms")
GEO_FORMATS = ("kml", "mavlink", "qgc", "litchi", "wpml")
#: Seconds a mission holds at each view before the photo, for the yaw and the gimbal to settle (``--hold``,
#: :func:`write`'s ``hold_s``).
HOLD_S = 3.0
#: Seconds it stays after the photo, for the shutter, before it moves on.
SHUTTER_S = 1.0
#: The autopilots a MAVLink mission is written for (``--autopilot``): ``px4`` (obeys NAV_WAYPOINT's
#: yaw and hold), ``ardupilot`` (4.4 or later: faces the next waypoint unless told by CONDITION_YAW;
#: IMAGE_START_CAPTURE) and ``ardupilot-4.3`` (before 4.4: DO_DIGICAM_CONTROL for the photo).
AUTOPILOTS = ("px4", "ardupilot", "ardupilot-4.3")
#: The command-line options of :func:`write`, flag -> argparse keywords: one table for ``viewplan
#: export`` and ``viewplan-client export`` (read by :func:`write_with_options`).
OPTIONS = {
    "--format": {"required": True, "choices": FORMATS},
    "--out": {"required": True, "help": "output file (mavlink, qgc, litchi, wpml: one file per flight)"},
    "--origin": {"default": None, "help": "lat,lon,alt of the mesh origin (degrees, degrees, metres AMSL); "
                 "required by kml, mavlink, qgc, litchi and wpml"},
    "--axes": {"default": None, "help": "where the mesh's x, y, z point: one each of E/W, N/S, U/D "
               "(default: from the plan's scene up, +z: ENU, +y: EUS; ENU for a plan without one)"},
    "--unit": {"type": float, "default": None, "help": "metres per mesh unit (default: the plan's metres_per_unit, "
               "else 1.0)"},
    "--mesh": {"default": None, "help": "mesh file: drawn into the gltf export; every other format's flight is "
               "checked against it"},
    "--autopilot": {"default": "px4", "choices": AUTOPILOTS,
                    "help": "what flies a mavlink or qgc mission (default: px4; docs/flights.md says what each "
                            "obeys)"},
    "--hold": {"type": float, "default": HOLD_S, "help": f"seconds to hold at each view before the photo (default: "
               f"{HOLD_S:g})"},
}
_AXIS = {"E": (0, 1), "W": (0, -1), "N": (1, 1), "S": (1, -1), "U": (2, 1), "D": (2, -1)}
# WGS84
_A, _F = 6378137.0, 1 / 298.257223563
_E2 = _F * (2 - _F)


#: The axes of a plan's scene up (``scene.up``) where none are given: up as told, x east where x is
#: not up, and the third axis making a right-handed frame.
AXES_FOR_UP = {"+z": "ENU", "-z": "ESD", "+y": "EUS", "-y": "EDN", "+x": "UEN", "-x": "DNE"}


def axes_of(plan: dict, axes: str | None) -> str:
    """``axes`` when given, else those of the plan's scene up (:data:`AXES_FOR_UP`), else ENU."""
    if axes is not None:
        return axes
    return AXES_FOR_UP.get((plan.get("scene") or {}).get("up"), "ENU")


def axes_matrix(axes: str) -> np.ndarray:
    """(3, 3) matrix taking mesh coordinates to east, north, up."""
    letters = str(axes).upper()
    m = np.zeros((3, 3))
    if len(letters) == 3 and all(c in _AXIS for c in letters):
        for i, c in enumerate(letters):
            row, sign = _AXIS[c]
            m[row, i] = sign
    if sorted(abs(m).argmax(axis=0)) != [0, 1, 2] or abs(m).sum() != 3:
        raise InvalidInputError(f"must name the mesh's x, y, z axes with one each of E/W, N/S, U/D (like ENU "
                                f"or EUS), got {axes!r}", "axes")
    return m


def parse_origin(text) -> tuple[float, float, float]:
    """``lat,lon,alt`` (degrees, degrees, metres) -> a checked 3-tuple."""
    try:
        lat, lon, alt = (float(v) for v in (text.split(",") if isinstance(text, str) else text))
    except (TypeError, ValueError):
        raise InvalidInputError(f"must be lat,lon,alt (degrees, degrees, metres), got {text!r}", "origin") from None
    if not (-90 <= lat <= 90 and -180 <= lon <= 180 and math.isfinite(alt)):
        raise InvalidInputError(f"latitude must lie in [-90, 90] and longitude in [-180, 180], got {text!r}",
                                "origin")
    return lat, lon, alt


def enu_to_geodetic(enu: np.ndarray, origin) -> np.ndarray:
    """(n, 3) east/north/up metres about ``origin`` (lat, lon, alt) -> (n, 3) lat, lon (deg), alt (m)."""
    lat0, lon0, h0 = np.radians(origin[0]), np.radians(origin[1]), origin[2]
    n0 = _A / np.sqrt(1 - _E2 * np.sin(lat0) ** 2)
    ecef0 = np.array([(n0 + h0) * np.cos(lat0) * np.cos(lon0), (n0 + h0) * np.cos(lat0) * np.sin(lon0),
                      (n0 * (1 - _E2) + h0) * np.sin(lat0)])
    sl, cl, so, co = np.sin(lat0), np.cos(lat0), np.sin(lon0), np.cos(lon0)
    rot = np.array([[-so, -sl * co, cl * co], [co, -sl * so, cl * so], [0, cl, sl]])  # columns: E, N, U
    x, y, z = (ecef0 + np.asarray(enu, float) @ rot.T).T
    lon = np.arctan2(y, x)
    p = np.hypot(x, y)
    lat = np.arctan2(z, p * (1 - _E2))
    for _ in range(8):  # fixed-point iteration; converges to < 1e-12 rad for points near the surface
        n = _A / np.sqrt(1 - _E2 * np.sin(lat) ** 2)
        h = p / np.cos(lat) - n
        lat = np.arctan2(z, p * (1 - _E2 * n / (n + h)))
    n = _A / np.sqrt(1 - _E2 * np.sin(lat) ** 2)
    h = p / np.cos(lat) - n
    return np.stack([np.degrees(lat), np.degrees(lon), h], axis=1)


def waypoints(plan: dict, axes: str | None = None) -> list[dict]:
    """The plan's waypoints in flying order.

    Each is ``{"seq", "flight" (from 1, as in every export), "kind" ("start" | "view" | "transit" |
    "land"), "view" (or None), "position" (3,), "target" (3,) or None, "heading_deg", "pitch_deg"}``.
    A view's target is the
    point on its optical axis nearest the object's centre; a transit point (a detour around the
    safety sphere) faces along the flight. ``axes``: see :func:`axes_of`.
    """
    m = axes_matrix(axes_of(plan, axes))
    poses = {p["view"]: p for p in plan.get("view_poses", [])}
    missing = [v for v in plan.get("views", []) if v not in poses]
    if missing or not plan.get("views"):
        raise InvalidInputError("the plan has no view poses: export the JSON of `viewplan plan --json`", "plan")
    center = np.asarray(plan.get("object", {}).get("center", [0.0, 0.0, 0.0]), float)
    out: list[dict] = []

    def add(kind, flight, view, pos, forward):
        pos = np.asarray(pos, float)
        target = None
        if view is not None:
            f = np.asarray(poses[view]["forward"], float)
            target = (pos + f * max(float((center - pos) @ f), 1e-9)).tolist()
        heading, pitch = _angles(m @ np.asarray(forward, float)) if forward is not None else (0.0, 0.0)
        out.append({"seq": len(out), "flight": flight, "kind": kind, "view": view, "position": pos.tolist(),
                    "target": target, "heading_deg": heading, "pitch_deg": pitch})

    legs = plan.get("legs")
    if not legs:  # no tour: the views in plan order
        for v in plan["views"]:
            add("view", 1, v, poses[v]["position"], poses[v]["forward"])
        return out
    for k, flight in enumerate(_by_flight(legs), start=1):
        first = flight[0]
        src = first["from"]
        view0 = src if src != "start" and k == 1 else None  # later flights take off from the first view again
        fwd0 = poses[view0]["forward"] if view0 is not None else _direction(first["path"])
        add("start" if view0 is None else "view", k, view0, first["path"][0], fwd0)
        for leg in flight:
            path = leg["path"]
            for a, b in zip(path[1:-1], path[2:], strict=False):
                add("transit", k, None, a, np.subtract(b, a))
            to = leg["to"]
            if to == "start" or (to == src and leg is flight[-1] and plan.get("tour_closed")):
                add("land", k, None, path[-1], _direction(path[-2:]))
            else:
                add("view", k, to, path[-1], poses[to]["forward"])
    return out


def _by_flight(legs: list[dict]) -> list[list[dict]]:
    groups: dict[int, list[dict]] = {}
    for leg in legs:
        groups.setdefault(leg.get("flight", 1), []).append(leg)
    return [groups[k] for k in sorted(groups)]


def _direction(path) -> np.ndarray:
    return np.subtract(path[-1], path[0])


def _angles(enu: np.ndarray) -> tuple[float, float]:
    e, n, u = enu
    horizontal = math.hypot(e, n)
    heading = math.degrees(math.atan2(e, n)) % 360.0 if horizontal > 1e-12 else 0.0
    return heading, math.degrees(math.atan2(u, horizontal))


def check_safe(plan: dict, mesh=None) -> None:
    """Refuse a plan whose flight is not safe in its own scene (``scene`` and ``flight_scene``): a
    waypoint below the ground plus the minimum altitude, or a leg nearer the surface than the
    clearance it was planned with. With ``mesh`` every segment flown is measured again (exactly,
    :class:`viewplan.motion.Scene`); without, the legs' recorded ``clearance`` is taken. The climb and
    descent at the take-off point are exempt from both.

    Raises
    ------
    FlightError
        Naming the waypoint or leg and by how much it misses.
    """
    from .errors import FlightError

    scene, fs = plan.get("scene") or {}, plan.get("flight_scene")
    legs = plan.get("legs") or []
    if scene.get("ground") is not None and legs and fs is None:
        raise FlightError("the plan's legs were not planned in its scene (a plan from an older viewplan): plan it "
                          "again")
    if fs is None:
        return
    from .motion import Scene, flown, least_clearance

    up, floor, clearance = np.asarray(fs["up"], float), fs.get("floor"), float(fs["clearance"])
    flight = None if mesh is None else Scene(mesh, clearance, tuple(fs["up"]), floor, fs.get("ceiling"))
    for k, leg in enumerate(legs):
        part = flown(leg, bool(fs.get("takeoff_climb")))
        what = f"leg {k} ({_name(leg['from'])} to {_name(leg['to'])})"
        low = math.inf if floor is None else float((part @ up).min(initial=math.inf) - floor)
        if low < -1e-6:
            raise FlightError(f"{what} flies {-low:.4g} mesh units below the floor (the ground plus min_altitude); "
                              "refusing to write it")
        near = float(leg.get("clearance", math.inf)) if flight is None else least_clearance(flight, part)
        if near < clearance * (1 - 1e-9):
            raise FlightError(f"{what} passes {near:.4g} mesh units from the surface, nearer than min_clearance "
                              f"{clearance:g}; refusing to write it")


def _name(label) -> str:
    return "the take-off point" if label == "start" else f"view {label}"


def write(plan: dict, fmt: str, out, axes: str | None = None, origin=None, unit_m: float | None = None,
          mesh=None, autopilot: str = "px4", hold_s: float = HOLD_S) -> list[Path]:
    """Write the plan's waypoints as ``fmt`` to ``out``; returns the files written.

    MAVLink writes one mission per flight (``NAME-flight2.waypoints``, ... after the first).
    ``mesh`` (a :class:`viewplan.mesh.Mesh`, optional) is drawn into the glTF beside the tour, and
    the flight is checked against it (:func:`check_safe`). ``unit_m`` None: the plan's
    ``metres_per_unit``, else 1.0. ``autopilot`` and ``hold_s``: how MAVLink and QGC missions hold,
    turn and shoot at each view (:func:`_missions`).
    """
    if unit_m is None:
        unit_m = float(plan.get("metres_per_unit") or (plan.get("camera") or {}).get("metres_per_unit") or 1.0)
    if fmt not in FORMATS:
        raise InvalidInputError(f"must be one of {', '.join(FORMATS)}, got {fmt!r}", "format")
    if not (isinstance(unit_m, int | float) and math.isfinite(unit_m) and unit_m > 0):
        raise InvalidInputError(f"must be a positive number of metres per mesh unit, got {unit_m!r}", "unit")
    if fmt in GEO_FORMATS and origin is None:
        raise InvalidInputError(f"{fmt} needs a geo-reference: the latitude, longitude and altitude of the mesh's "
                                "origin (lat,lon,alt) and the meaning of its axes", "origin")
    if fmt not in ("gltf", "transforms"):
        check_safe(plan, mesh)
    axes = axes_of(plan, axes)
    wps = waypoints(plan, axes)
    up = np.array([w["position"] for w in wps]) @ axes_matrix(axes)[2] * unit_m
    first = {}
    for w, u in zip(wps, up, strict=True):  # height above the flight's take-off point, as flight apps take it
        w["height_m"] = float(u - first.setdefault(w["flight"], u))
    geo = None
    if origin is not None:
        lat_lon_alt = parse_origin(origin)
        enu = np.array([w["position"] for w in wps]) @ axes_matrix(axes).T * unit_m
        geo = enu_to_geodetic(enu, lat_lon_alt)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    return {"csv": _csv, "json": _json, "kml": _kml, "mavlink": _mavlink, "qgc": _qgc, "litchi": _litchi,
            "wpml": _wpml, "gltf": _gltf, "transforms": _transforms}[fmt](
        plan, wps, geo, out, axes=axes, unit_m=unit_m, mesh=mesh, autopilot=autopilot, hold_s=hold_s)


CSV_COLUMNS = ("seq", "flight", "kind", "view", "x", "y", "z", "target_x", "target_y", "target_z", "heading_deg",
               "pitch_deg", "height_m")


def _csv(plan, wps, geo, out, **_) -> list[Path]:
    with open(out, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS + (("lat", "lon", "alt_m") if geo is not None else ()))
        for i, p in enumerate(wps):
            t = p["target"] or ["", "", ""]
            row = [p["seq"], p["flight"], p["kind"], "" if p["view"] is None else p["view"], *p["position"], *t,
                   f"{p['heading_deg']:.6f}", f"{p['pitch_deg']:.6f}", f"{p['height_m']:.4f}"]
            if geo is not None:
                row += [f"{geo[i, 0]:.9f}", f"{geo[i, 1]:.9f}", f"{geo[i, 2]:.4f}"]
            w.writerow(row)
    return [out]


#: Litchi's mission CSV columns, as its Mission Hub imports and exports them.
LITCHI_COLUMNS = ("latitude", "longitude", "altitude(m)", "heading(deg)", "curvesize(m)", "rotationdir", "gimbalmode",
                  "gimbalpitchangle", *(f"action{part}{k}" for k in range(1, 16) for part in ("type", "param")),
                  "altitudemode", "speed(m/s)", "poi_latitude", "poi_longitude", "poi_altitude(m)",
                  "poi_altitudemode", "photo_timeinterval", "photo_distinterval")
#: Litchi's waypoint actions (its CSV's ``actiontypeK``; ``actionparamK`` in brackets).
LITCHI_STAY, LITCHI_TAKE_PHOTO, LITCHI_ROTATE, LITCHI_TILT, LITCHI_NO_ACTION = 0, 1, 4, 5, -1  # ms; -; deg; deg


def _litchi(plan, wps, geo, out, hold_s=HOLD_S, **_) -> list[Path]:
    """Litchi mission CSV, one per flight: the view and transit waypoints (Litchi takes off and lands
    itself) at their altitude above the take-off point (``altitudemode`` 0), heading, gimbal pitch
    interpolated between waypoints (``gimbalmode`` 2). At each view the actions turn the aircraft to
    its heading and tilt the gimbal (so the photo's pose holds whatever the mission's heading mode),
    stay ``hold_s``, take one photo and stay :data:`SHUTTER_S`."""
    files = []
    for k, idx in _flights(wps):
        home = geo[idx[0]]
        _check_gimbal(wps, idx, k, "Litchi")
        path = _flight_path(out, k)
        with open(path, "w", newline="") as fh:
            w = csv.writer(fh)
            w.writerow(LITCHI_COLUMNS)
            for i in idx:
                p = wps[i]
                if p["kind"] in ("start", "land"):
                    continue
                actions = [LITCHI_ROTATE, round(p["heading_deg"], 2), LITCHI_TILT, round(p["pitch_deg"], 2),
                           LITCHI_STAY, round(1000 * hold_s), LITCHI_TAKE_PHOTO, 0, LITCHI_STAY,
                           round(1000 * SHUTTER_S)] if p["kind"] == "view" else []
                actions += [LITCHI_NO_ACTION, 0] * (15 - len(actions) // 2)
                w.writerow([f"{geo[i, 0]:.9f}", f"{geo[i, 1]:.9f}", f"{geo[i, 2] - home[2]:.3f}",
                            f"{p['heading_deg']:.2f}", 0, 0, 2, f"{p['pitch_deg']:.2f}", *actions, 0,
                            f"{SPEED_MS:g}", 0, 0, 0, 0, -1, -1])
        files.append(path)
    return files


def _check_gimbal(wps, idx, k: int, app: str) -> None:
    pitch = [wps[i]["pitch_deg"] for i in idx if wps[i]["kind"] == "view"]
    if pitch and not (GIMBAL_PITCH_DEG[0] <= min(pitch) and max(pitch) <= GIMBAL_PITCH_DEG[1]):
        raise InvalidInputError(f"flight {k}: a view's gimbal pitch ({min(pitch):.1f}..{max(pitch):.1f} degrees) "
                                f"is outside {app}'s {GIMBAL_PITCH_DEG[0]:g}..{GIMBAL_PITCH_DEG[1]:g}; plan "
                                "with a ground (its gimbal limits default to that range)", "format")


#: DJI's WPML (KMZ) namespace, and the aircraft a mission names (droneEnumValue, droneSubEnumValue):
#: 77, 0 is the Mavic 3 Enterprise; DJI Pilot 2 asks to change it when another aircraft opens it.
WPML_NS, WPML_DRONE = "http://www.dji.com/wpmz/1.0.2", (77, 0)


def _wpml(plan, wps, geo, out, hold_s=HOLD_S, **_) -> list[Path]:
    """DJI WPML missions (KMZ: ``wpmz/template.kml`` and ``wpmz/waylines.wpml``), one per flight:
    the view and transit waypoints (the aircraft takes off and returns home itself) at their height
    above the take-off point (``relativeToStartPoint``), straight legs stopping at each waypoint, its
    heading, and at each view the gimbal's pitch, the aircraft's heading, a hover of ``hold_s`` and one
    photo."""
    import time
    import zipfile

    files = []
    for k, idx in _flights(wps):
        _check_gimbal(wps, idx, k, "DJI's gimbals")
        home = geo[idx[0]]
        points = [i for i in idx if wps[i]["kind"] in ("view", "transit")]
        placemarks = []
        for n, i in enumerate(points):
            p = wps[i]
            heading = (p["heading_deg"] + 180.0) % 360.0 - 180.0
            actions = ""
            if p["kind"] == "view":
                actions = (
                    f"<wpml:actionGroup><wpml:actionGroupId>{n}</wpml:actionGroupId>"
                    f"<wpml:actionGroupStartIndex>{n}</wpml:actionGroupStartIndex>"
                    f"<wpml:actionGroupEndIndex>{n}</wpml:actionGroupEndIndex>"
                    "<wpml:actionGroupMode>sequence</wpml:actionGroupMode>"
                    "<wpml:actionTrigger><wpml:actionTriggerType>reachPoint</wpml:actionTriggerType></wpml:actionTrigger>"
                    "<wpml:action><wpml:actionId>0</wpml:actionId><wpml:actionActuatorFunc>gimbalRotate"
                    "</wpml:actionActuatorFunc><wpml:actionActuatorFuncParam>"
                    "<wpml:gimbalHeadingYawBase>aircraft</wpml:gimbalHeadingYawBase>"
                    "<wpml:gimbalRotateMode>absoluteAngle</wpml:gimbalRotateMode>"
                    f"<wpml:gimbalPitchRotateEnable>1</wpml:gimbalPitchRotateEnable>"
                    f"<wpml:gimbalPitchRotateAngle>{p['pitch_deg']:.2f}</wpml:gimbalPitchRotateAngle>"
                    "<wpml:gimbalRollRotateEnable>0</wpml:gimbalRollRotateEnable><wpml:gimbalRollRotateAngle>0"
                    "</wpml:gimbalRollRotateAngle><wpml:gimbalYawRotateEnable>0</wpml:gimbalYawRotateEnable>"
                    "<wpml:gimbalYawRotateAngle>0</wpml:gimbalYawRotateAngle><wpml:gimbalRotateTimeEnable>0"
                    "</wpml:gimbalRotateTimeEnable><wpml:gimbalRotateTime>0</wpml:gimbalRotateTime>"
                    "<wpml:payloadPositionIndex>0</wpml:payloadPositionIndex></wpml:actionActuatorFuncParam>"
                    "</wpml:action><wpml:action><wpml:actionId>1</wpml:actionId><wpml:actionActuatorFunc>rotateYaw"
                    f"</wpml:actionActuatorFunc><wpml:actionActuatorFuncParam><wpml:aircraftHeading>{heading:.2f}"
                    "</wpml:aircraftHeading><wpml:aircraftPathMode>counterClockwise</wpml:aircraftPathMode>"
                    "</wpml:actionActuatorFuncParam></wpml:action><wpml:action><wpml:actionId>2</wpml:actionId>"
                    "<wpml:actionActuatorFunc>hover</wpml:actionActuatorFunc><wpml:actionActuatorFuncParam>"
                    f"<wpml:hoverTime>{hold_s:g}</wpml:hoverTime></wpml:actionActuatorFuncParam></wpml:action>"
                    "<wpml:action><wpml:actionId>3</wpml:actionId><wpml:actionActuatorFunc>takePhoto"
                    "</wpml:actionActuatorFunc><wpml:actionActuatorFuncParam><wpml:payloadPositionIndex>0"
                    f"</wpml:payloadPositionIndex><wpml:fileSuffix>view{p['view']}</wpml:fileSuffix>"
                    "</wpml:actionActuatorFuncParam></wpml:action></wpml:actionGroup>")
            placemarks.append(
                f"<Placemark><Point><coordinates>{geo[i, 1]:.9f},{geo[i, 0]:.9f}</coordinates></Point>"
                f"<wpml:index>{n}</wpml:index><wpml:executeHeight>{geo[i, 2] - home[2]:.3f}</wpml:executeHeight>"
                f"<wpml:waypointSpeed>{SPEED_MS:g}</wpml:waypointSpeed>"
                "<wpml:waypointHeadingParam><wpml:waypointHeadingMode>smoothTransition</wpml:waypointHeadingMode>"
                f"<wpml:waypointHeadingAngle>{heading:.2f}</wpml:waypointHeadingAngle>"
                "<wpml:waypointHeadingAngleEnable>1</wpml:waypointHeadingAngleEnable>"
                "<wpml:waypointHeadingPathMode>followBadArc</wpml:waypointHeadingPathMode></wpml:waypointHeadingParam>"
                "<wpml:waypointTurnParam><wpml:waypointTurnMode>toPointAndStopWithDiscontinuityCurvature"
                "</wpml:waypointTurnMode><wpml:waypointTurnDampingDist>0</wpml:waypointTurnDampingDist>"
                f"</wpml:waypointTurnParam><wpml:useStraightLine>1</wpml:useStraightLine>{actions}</Placemark>")
        config = ("<wpml:missionConfig><wpml:flyToWaylineMode>safely</wpml:flyToWaylineMode>"
                  "<wpml:finishAction>goHome</wpml:finishAction><wpml:exitOnRCLost>executeLostAction"
                  "</wpml:exitOnRCLost><wpml:executeRCLostAction>goBack</wpml:executeRCLostAction>"
                  f"<wpml:takeOffSecurityHeight>{max(2.0, min(p[2] - home[2] for p in geo[points])):.1f}"
                  f"</wpml:takeOffSecurityHeight><wpml:globalTransitionalSpeed>{SPEED_MS:g}"
                  "</wpml:globalTransitionalSpeed><wpml:droneInfo>"
                  f"<wpml:droneEnumValue>{WPML_DRONE[0]}</wpml:droneEnumValue>"
                  f"<wpml:droneSubEnumValue>{WPML_DRONE[1]}</wpml:droneSubEnumValue></wpml:droneInfo>"
                  "</wpml:missionConfig>")
        head = ('<?xml version="1.0" encoding="UTF-8"?>\n'
                f'<kml xmlns="http://www.opengis.net/kml/2.2" xmlns:wpml="{WPML_NS}">')
        stamp = int(time.time() * 1000)
        template = (f"{head}<Document><wpml:author>viewplan</wpml:author><wpml:createTime>{stamp}</wpml:createTime>"
                    f"<wpml:updateTime>{stamp}</wpml:updateTime>{config}<Folder>"
                    "<wpml:templateType>waypoint</wpml:templateType><wpml:templateId>0</wpml:templateId>"
                    "<wpml:waylineCoordinateSysParam><wpml:coordinateMode>WGS84</wpml:coordinateMode>"
                    "<wpml:heightMode>relativeToStartPoint</wpml:heightMode></wpml:waylineCoordinateSysParam>"
                    f"<wpml:autoFlightSpeed>{SPEED_MS:g}</wpml:autoFlightSpeed>{''.join(placemarks)}</Folder>"
                    "</Document></kml>\n")
        waylines = (f"{head}<Document>{config}<Folder><wpml:templateId>0</wpml:templateId>"
                    "<wpml:executeHeightMode>relativeToStartPoint</wpml:executeHeightMode>"
                    f"<wpml:waylineId>0</wpml:waylineId><wpml:autoFlightSpeed>{SPEED_MS:g}</wpml:autoFlightSpeed>"
                    f"{''.join(placemarks)}</Folder></Document></kml>\n")
        path = _flight_path(out, k)
        with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("wpmz/template.kml", template)
            z.writestr("wpmz/waylines.wpml", waylines)
        files.append(path)
    return files


def _transforms(plan, wps, geo, out, unit_m, **_) -> list[Path]:
    """``transforms.json`` in the nerfstudio convention, for NeRF or Gaussian-splatting capture: one
    pinhole intrinsics block (the physical camera's image size when the plan has one, else the rendered
    size) and each view's camera-to-world matrix (OpenGL axes: x right, y up, looking down -z), in
    flying order, positions in metres (``unit_m`` per mesh unit)."""
    cam = plan.get("camera") or {}
    w, h = (cam["width_px"], cam["height_px"]) if cam else (plan["image"]["width"], plan["image"]["height"])
    poses = {p["view"]: p for p in plan["view_poses"]}
    order = [p["view"] for p in wps if p["kind"] == "view"]
    frames = []
    for v in order:
        pose = poses[v]
        fwd, up = np.asarray(pose["forward"], float), np.asarray(pose["up"], float)
        right = np.cross(fwd, up)
        c2w = np.eye(4)
        c2w[:3, 0], c2w[:3, 1], c2w[:3, 2] = right / np.linalg.norm(right), up, -fwd
        c2w[:3, 3] = np.asarray(pose["position"], float) * unit_m
        frames.append({"file_path": f"images/view_{v:05d}.jpg", "view": v, "transform_matrix": c2w.tolist()})
    fl = 0.5 * h / math.tan(math.radians(poses[order[0]]["yfov_deg"]) / 2)
    doc = {"camera_model": "OPENCV", "w": int(w), "h": int(h), "fl_x": fl, "fl_y": fl, "cx": w / 2, "cy": h / 2,
           "k1": 0.0, "k2": 0.0, "p1": 0.0, "p2": 0.0, "frames": frames}
    out.write_text(json.dumps(doc, indent=1))
    return [out]


def _json(plan, wps, geo, out, axes, unit_m, **_) -> list[Path]:
    if geo is not None:
        for p, g in zip(wps, geo, strict=True):
            p["lat"], p["lon"], p["alt_m"] = (float(x) for x in g)
    doc = {"frame": {"axes": axes, "units": "mesh units", "metres_per_unit": unit_m,
                     "heading": "degrees clockwise from north", "pitch": "degrees above the horizon"},
           "n_flights": max(p["flight"] for p in wps), "tour_length": plan.get("tour_length"), "waypoints": wps}
    out.write_text(json.dumps(doc, indent=1))
    return [out]


def _kml(plan, wps, geo, out, **_) -> list[Path]:
    from xml.sax.saxutils import escape

    lines = ['<?xml version="1.0" encoding="UTF-8"?>', '<kml xmlns="http://www.opengis.net/kml/2.2">', "<Document>",
             f"<name>{escape(plan.get('method', 'viewplan'))} plan: {len(plan['views'])} views</name>"]
    for k, idx in _flights(wps):
        lines += ["<Folder>", f"<name>flight {k}</name>"]
        for i in idx:
            p, (lat, lon, alt) = wps[i], geo[i]
            if p["kind"] == "transit":
                continue
            name = f"view {p['view']}" if p["view"] is not None else p["kind"]
            lines += ["<Placemark>", f"<name>{p['seq']}: {name}</name>",
                      f"<Camera><longitude>{lon:.9f}</longitude><latitude>{lat:.9f}</latitude>"
                      f"<altitude>{alt:.4f}</altitude><heading>{p['heading_deg']:.4f}</heading>"
                      f"<tilt>{90 + p['pitch_deg']:.4f}</tilt><altitudeMode>absolute</altitudeMode></Camera>",
                      f"<Point><altitudeMode>absolute</altitudeMode><coordinates>{lon:.9f},{lat:.9f},{alt:.4f}"
                      "</coordinates></Point>", "</Placemark>"]
        coords = " ".join(f"{geo[i, 1]:.9f},{geo[i, 0]:.9f},{geo[i, 2]:.4f}" for i in idx)
        lines += ["<Placemark>", f"<name>flight {k} path</name>", "<LineString><altitudeMode>absolute"
                  f"</altitudeMode><coordinates>{coords}</coordinates></LineString>", "</Placemark>", "</Folder>"]
    lines += ["</Document>", "</kml>"]
    out.write_text("\n".join(lines) + "\n")
    return [out]


#: MAVLink commands (common.xml)
NAV_WAYPOINT, NAV_RTL, NAV_LAND, NAV_TAKEOFF, NAV_DELAY = 16, 20, 21, 22, 93
CONDITION_YAW, DO_CHANGE_SPEED, DO_DIGICAM_CONTROL, GIMBAL_PITCHYAW, IMAGE_START_CAPTURE = 115, 178, 203, 1000, 2000
FRAME_GLOBAL = 0  # altitudes above mean sea level (the home item)
FRAME_MISSION = 2  # a command with no position (DO_CHANGE_SPEED, the gimbal, the camera, the yaw)
FRAME_GLOBAL_RELATIVE_ALT = 3  # altitudes above home, the take-off point (every other position)
#: Ground speed of a mission unless told (m/s), set by its DO_CHANGE_SPEED item.
SPEED_MS = 5.0


def _missions(wps, geo, autopilot: str = "px4", hold_s: float = HOLD_S) -> list[tuple[int, list[tuple]]]:
    """(flight, items) per flight; an item is (command, frame, (param1..4), lat, lon, alt).

    Home (absolute altitude), a vertical take-off to the first waypoint's height, the speed, then
    every waypoint at its altitude above home. Each view is reached with its gimbal pitch set on the
    way (the gimbal command comes before the view's waypoint, so it runs once the previous one is
    reached), faces its heading (px4: the waypoint's yaw; ardupilot: CONDITION_YAW on arrival), holds
    ``hold_s`` seconds, takes one photo (sequence numbers from 1), stays :data:`SHUTTER_S`, and moves
    on. The flight ends where it took off: the planned return leg to the point above home, then a
    vertical landing (NAV_LAND), never an RTL straight line through the object.
    """
    if autopilot not in AUTOPILOTS:
        raise InvalidInputError(f"must be one of {', '.join(AUTOPILOTS)}, got {autopilot!r}", "autopilot")
    if not (isinstance(hold_s, int | float) and math.isfinite(hold_s) and 0 <= hold_s <= 3600):
        raise InvalidInputError(f"must be a number of seconds in [0, 3600], got {hold_s!r}", "hold")
    px4 = autopilot == "px4"
    out = []
    shot = 0
    for k, idx in _flights(wps):
        home = geo[idx[0]]
        items = [(NAV_WAYPOINT, FRAME_GLOBAL, (0, 0, 0, 0), *home)]  # home: the take-off point
        todo = idx[1:] if wps[idx[0]]["kind"] == "start" else idx
        first = geo[todo[0]] if todo else home
        items.append((NAV_TAKEOFF, FRAME_GLOBAL_RELATIVE_ALT, (0, 0, 0, math.nan if px4 else 0), home[0], home[1],
                      max(first[2] - home[2], 0.0)))
        items.append((DO_CHANGE_SPEED, FRAME_MISSION, (1, SPEED_MS, -1, 0), 0.0, 0.0, 0.0))
        for i in todo:
            p = wps[i]
            rel = geo[i][2] - home[2]
            if p["kind"] == "land":  # above home, then straight down
                if abs(geo[i][0] - home[0]) + abs(geo[i][1] - home[1]) > 0 or rel > 0:
                    items.append((NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT, (0, 0, 0, math.nan if px4 else 0),
                                  geo[i][0], geo[i][1], rel))
                items.append((NAV_LAND, FRAME_GLOBAL_RELATIVE_ALT, (0, 0, 0, math.nan if px4 else 0),
                              home[0], home[1], 0.0))
                continue
            heading = round(p["heading_deg"], 4)
            if p["kind"] != "view":
                items.append((NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT, (0, 0, 0, math.nan if px4 else 0),
                              geo[i][0], geo[i][1], rel))
                continue
            shot += 1
            # pitch, roll, pitch rate, yaw rate (NaN: unchanged); flags 0; gimbal id 0 (the primary)
            items.append((GIMBAL_PITCHYAW, FRAME_MISSION, (round(p["pitch_deg"], 4), math.nan, math.nan, math.nan),
                          0.0, 0.0, 0.0))
            if px4:
                items.append((NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT, (hold_s, 0, 0, heading), geo[i][0], geo[i][1],
                              rel))
            else:  # reach it, turn (absolute heading, default rate, shortest way), hold
                items.append((NAV_WAYPOINT, FRAME_GLOBAL_RELATIVE_ALT, (0, 0, 0, 0), geo[i][0], geo[i][1], rel))
                items.append((CONDITION_YAW, FRAME_MISSION, (heading, 0, 0, 0), 0.0, 0.0, 0.0))
                items.append((NAV_DELAY, FRAME_MISSION, (hold_s, -1, -1, -1), 0.0, 0.0, 0.0))
            if autopilot == "ardupilot-4.3":  # session, zoom, zoom step, focus lock, shoot, command id
                items.append((DO_DIGICAM_CONTROL, FRAME_MISSION, (0, 0, 0, 0), 1.0, float(shot), 0.0))
            else:  # camera id 0 (all), interval 0, one image, sequence number
                items.append((IMAGE_START_CAPTURE, FRAME_MISSION, (0, 0, 1, shot), 0.0, 0.0, 0.0))
            items.append((NAV_DELAY, FRAME_MISSION, (SHUTTER_S, -1, -1, -1), 0.0, 0.0, 0.0))
        out.append((k, items))
    return out


def _flights(wps: list[dict]) -> list[tuple[int, list[int]]]:
    """(flight number, indices of its waypoints in ``wps``) per flight, in order."""
    groups: dict[int, list[int]] = {}
    for i, p in enumerate(wps):
        groups.setdefault(p["flight"], []).append(i)
    return sorted(groups.items())


def _flight_path(out: Path, k: int) -> Path:
    """Flight 1 goes to ``out``, flight k to ``NAME-flightK.ext`` beside it."""
    return out if k == 1 else out.with_name(f"{out.stem}-flight{k}{out.suffix}")


def _mavlink(plan, wps, geo, out, autopilot="px4", hold_s=HOLD_S, **_) -> list[Path]:
    """``QGC WPL 110`` text, one mission per flight (:func:`_missions`)."""
    files = []
    missions = _missions(wps, geo, autopilot, hold_s)
    for k, items in missions:
        rows = [[n, 1 if n == 0 else 0, frame, cmd, *(str(x) for x in params), f"{lat:.9f}", f"{lon:.9f}",
                 f"{alt:.4f}", 1] for n, (cmd, frame, params, lat, lon, alt) in enumerate(items)]
        path = _flight_path(out, k)
        path.write_text("QGC WPL 110\n" + "".join("\t".join(str(x) for x in r) + "\n" for r in rows))
        files.append(path)
    return files


def _qgc(plan, wps, geo, out, autopilot="px4", hold_s=HOLD_S, **_) -> list[Path]:
    """QGroundControl ``.plan`` JSON (its ``Plan`` file, mission version 2), one per flight: the
    items of :func:`_missions` after home, which becomes ``plannedHomePosition``; NaN params are
    null, as QGroundControl writes them; ``firmwareType`` names the autopilot (12 PX4, 3 ArduPilot)."""
    files = []
    missions = _missions(wps, geo, autopilot, hold_s)
    for k, items in missions:
        home = items[0][3:]
        simple = [{"type": "SimpleItem", "autoContinue": True, "command": cmd, "doJumpId": n + 1, "frame": frame,
                   "params": [None if isinstance(x, float) and math.isnan(x) else x for x in (*params, lat, lon, alt)]}
                  for n, (cmd, frame, params, lat, lon, alt) in enumerate(items[1:])]
        doc = {"fileType": "Plan", "version": 1, "groundStation": "QGroundControl",
               "mission": {"version": 2, "firmwareType": 12 if autopilot == "px4" else 3, "vehicleType": 2,
                           "cruiseSpeed": SPEED_MS,
                           "hoverSpeed": SPEED_MS, "plannedHomePosition": list(home), "items": simple},
               "geoFence": {"version": 2, "circles": [], "polygons": []},
               "rallyPoints": {"version": 2, "points": []}}
        path = _flight_path(out, k)
        path.write_text(json.dumps(doc, indent=1))
        files.append(path)
    return files


#: East, north, up -> glTF's axes (+y up, +z towards the viewer: x east, y up, z south), right-handed.
ENU_TO_GLTF = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


def _gltf(plan, wps, geo, out, axes="ENU", mesh=None, **_) -> list[Path]:
    """The mesh, the tour and the views' frusta, turned from the scene's axes into glTF's +y up."""
    import trimesh

    scene = trimesh.Scene()
    if mesh is not None:
        scene.add_geometry(trimesh.Trimesh(mesh.vertices, mesh.faces, process=False), geom_name="object")
    pts = np.array([p["position"] for p in wps])
    segs = [[pts[i], pts[i + 1]] for i in range(len(wps) - 1) if wps[i]["flight"] == wps[i + 1]["flight"]]
    if segs:
        scene.add_geometry(trimesh.load_path(np.array(segs)), geom_name="tour")
    radius = float(plan.get("object", {}).get("radius", 1.0))
    for pose in plan["view_poses"]:
        scene.add_geometry(trimesh.load_path(_frustum(pose, 0.15 * radius)), geom_name=f"view {pose['view']}")
    turn = np.eye(4)
    turn[:3, :3] = ENU_TO_GLTF @ axes_matrix(axes)
    scene.apply_transform(turn)
    if out.suffix.lower() == ".gltf":  # glTF JSON, its buffers embedded as data URIs: one self-contained file
        out.write_bytes(trimesh.exchange.gltf.export_gltf(scene, embed_buffers=True)["model.gltf"])
    else:
        out.write_bytes(scene.export(file_type="glb"))
    return [out]


def _frustum(pose: dict, depth: float) -> np.ndarray:
    """(8, 2, 3) line segments of a camera pyramid of the given depth (4:3 aspect)."""
    p, f, u = (np.asarray(pose[k], float) for k in ("position", "forward", "up"))
    r = np.cross(f, u)
    h = depth * math.tan(math.radians(pose.get("yfov_deg", 60.0)) / 2)
    corners = [p + depth * f + sx * h * 4 / 3 * r + sy * h * u for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]
    return np.array([[p, c] for c in corners] + [[corners[i], corners[(i + 1) % 4]] for i in range(4)])


def write_with_options(plan: dict, args) -> list:
    """:func:`write` with the parsed flags of :data:`OPTIONS`; the files written."""
    mesh = None
    if args.mesh:
        from . import mesh as vm

        mesh = vm.load(args.mesh)
    return write(plan, args.format, args.out, axes=args.axes, origin=args.origin, unit_m=args.unit, mesh=mesh,
                 autopilot=args.autopilot, hold_s=args.hold)
