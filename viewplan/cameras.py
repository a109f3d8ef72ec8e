"""Pinhole camera sets: arrays, deterministic generators, JSON I/O, GL matrices.

A camera is position, forward, up, vertical field of view, znear and zfar; all cameras of
one set share the image size (one renderer). Pixel centres sit at +0.5, the principal point
at the image centre, pixels are square.
"""

from __future__ import annotations

import hashlib
import json
import math
import numbers
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .checks import is_int, is_real
from .errors import CameraError
from .mesh import Mesh, frozen

DEFAULT_WIDTH, DEFAULT_HEIGHT, DEFAULT_YFOV_DEG = 640, 480, 60.0
DEFAULT_YFOV_RAD = float(np.radians(DEFAULT_YFOV_DEG))
MAX_CAMERAS = 100_000
MAX_IMAGE_SIDE = 8192
#: Vertical fields of view the renderer's float32 matrices represent, in degrees.
MIN_YFOV_DEG, MAX_YFOV_DEG = 0.01, 179.9
#: Largest coordinate magnitude and clip distance, in mesh units (float32 GL keeps them finite).
MAX_COORD, MIN_ZNEAR, MAX_ZFAR = 1e9, 1e-9, 1e12
GENERATORS = ("sphere", "hemisphere", "surface", "orbit")


@dataclass(frozen=True, eq=False)
class Cameras:
    """A set of V pinhole cameras sharing one image size; build it with :func:`make` (arrays copied
    and read-only).

    Parameters
    ----------
    position, forward, up : (V, 3) float64
        ``forward`` and ``up`` are unit vectors, ``up`` orthogonal to ``forward``.
    yfov, znear, zfar : (V,) float64
        Vertical field of view in radians; clip distances.
    width, height : int
    """

    position: np.ndarray
    forward: np.ndarray
    up: np.ndarray
    yfov: np.ndarray
    znear: np.ndarray
    zfar: np.ndarray
    width: int
    height: int

    def __len__(self) -> int:
        return len(self.position)

    @cached_property
    def hash(self) -> str:
        h = hashlib.sha256(f"{self.width}x{self.height}".encode())
        for a in (self.position, self.forward, self.up, self.yfov, self.znear, self.zfar):
            h.update(np.ascontiguousarray(a, dtype="<f8").tobytes())
        return h.hexdigest()

    def rotation(self, i: int) -> np.ndarray:
        """(3, 3) camera-to-world rotation; columns right, up, backward (OpenGL convention)."""
        f, u = self.forward[i], self.up[i]
        right = np.cross(f, u)
        return np.stack([right, u, -f], axis=1)

    def view_matrix(self, i: int) -> np.ndarray:
        """(4, 4) world-to-camera matrix."""
        r = self.rotation(i)
        m = np.eye(4)
        m[:3, :3] = r.T
        m[:3, 3] = -r.T @ self.position[i]
        return m

    def projection_matrix(self, i: int) -> np.ndarray:
        """(4, 4) OpenGL perspective matrix, principal point at the image centre."""
        t = 1.0 / np.tan(0.5 * self.yfov[i])
        n, f = self.znear[i], self.zfar[i]
        p = np.zeros((4, 4))
        p[0, 0] = t * self.height / self.width
        p[1, 1] = t
        p[2, 2] = (f + n) / (n - f)
        p[2, 3] = 2.0 * f * n / (n - f)
        p[3, 2] = -1.0
        return p

    def pixel_rays(self, i: int) -> tuple[np.ndarray, np.ndarray]:
        """Rays through pixel centres, row 0 at the top.

        Returns
        -------
        origin : (3,) float64
        directions : (H * W, 3) float64, unit length, row-major over (row, column)
        """
        w, h = self.width, self.height
        t = np.tan(0.5 * self.yfov[i])
        x = ((np.arange(w) + 0.5) / w * 2.0 - 1.0) * t * w / h
        y = (1.0 - (np.arange(h) + 0.5) / h * 2.0) * t
        xx, yy = np.meshgrid(x, y)
        d = np.stack([xx.ravel(), yy.ravel(), -np.ones(w * h)], axis=1) @ self.rotation(i).T
        return self.position[i], d / np.linalg.norm(d, axis=1, keepdims=True)


def make(position, forward, up=None, yfov=DEFAULT_YFOV_RAD, znear=None, zfar=None,
         width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT) -> Cameras:
    """Validate arrays and build :class:`Cameras`; ``up`` is orthogonalised against ``forward``.

    Raises
    ------
    CameraError
        Empty set, wrong shapes, non-finite values, zero directions, bad fov/clip/image size.
    """
    try:
        pos = np.atleast_2d(np.array(position, dtype=np.float64))  # copies: inputs stay the caller's
        fwd = np.atleast_2d(np.array(forward, dtype=np.float64))
    except (TypeError, ValueError) as exc:
        raise CameraError(f"positions/directions are not numeric ({exc})") from None
    n = len(pos)
    if pos.size == 0 or n == 0:
        raise CameraError("the camera set is empty")
    if n > MAX_CAMERAS:
        raise CameraError(f"{n} cameras exceeds the limit of {MAX_CAMERAS}")
    if pos.shape != (n, 3) or fwd.shape != (n, 3):
        raise CameraError(f"position and forward must be (V, 3), got {pos.shape} and {fwd.shape}")
    if not (isinstance(width, (int, np.integer)) and isinstance(height, (int, np.integer))) or not (
        1 <= width <= MAX_IMAGE_SIDE and 1 <= height <= MAX_IMAGE_SIDE
    ):
        raise CameraError(f"image size must be integers in [1, {MAX_IMAGE_SIDE}], got {width}x{height}", "width")
    yf = np.broadcast_to(np.asarray(yfov, dtype=np.float64), (n,)).copy()
    if not np.all(np.isfinite(yf)) or np.any((yf < np.radians(MIN_YFOV_DEG)) | (yf > np.radians(MAX_YFOV_DEG))):
        raise CameraError(f"must lie in [{MIN_YFOV_DEG:g}, {MAX_YFOV_DEG:g}] degrees", "yfov_deg")
    for name, a in (("position", pos), ("forward", fwd)):
        if not np.isfinite(a).all() or np.abs(a).max() > MAX_COORD:
            raise CameraError(f"needs finite values of magnitude at most {_g(MAX_COORD)}", f"cameras.{name}")
    norm = np.linalg.norm(fwd, axis=1, keepdims=True)
    if np.any(norm == 0):
        raise CameraError("a camera has a zero forward direction", "cameras.forward")
    fwd = fwd / norm
    u = _default_up(fwd) if up is None else np.atleast_2d(np.asarray(up, dtype=np.float64))
    if u.shape != (n, 3) or not np.isfinite(u).all() or np.abs(u).max() > MAX_COORD:
        raise CameraError("up must be finite (V, 3)", "cameras.up")
    u = u - np.sum(u * fwd, axis=1, keepdims=True) * fwd
    un = np.linalg.norm(u, axis=1, keepdims=True)
    if np.any(un < 1e-9):
        raise CameraError("a camera's up is parallel to its forward direction", "cameras.up")
    zn = np.broadcast_to(np.asarray(1e-2 if znear is None else znear, dtype=np.float64), (n,)).copy()
    zf = np.broadcast_to(np.asarray(1e3 if zfar is None else zfar, dtype=np.float64), (n,)).copy()
    if not (np.isfinite(zn).all() and np.isfinite(zf).all()) or np.any(zn < MIN_ZNEAR) or np.any(zf <= zn) \
            or np.any(zf > MAX_ZFAR):
        raise CameraError(f"need {_g(MIN_ZNEAR)} <= znear < zfar <= {_g(MAX_ZFAR)} mesh units", "znear")
    return Cameras(*(frozen(a) for a in (pos, fwd, u / un, yf, zn, zf)), int(width), int(height))


def _default_up(forward: np.ndarray) -> np.ndarray:
    """World +z, or +y where the view is (nearly) vertical."""
    up = np.tile([0.0, 0.0, 1.0], (len(forward), 1))
    vertical = np.abs(forward[:, 2]) > 0.99
    up[vertical] = (0.0, 1.0, 0.0)
    return up


def fibonacci_sphere(n: int) -> np.ndarray:
    """(n, 3) evenly spread unit vectors (golden-angle spiral), deterministic."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    r = np.sqrt(np.clip(1.0 - z * z, 0.0, None))
    phi = i * np.pi * (3.0 - np.sqrt(5.0))
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=1)


def generate(spec: str, mesh: Mesh, width: int = DEFAULT_WIDTH, height: int = DEFAULT_HEIGHT,
             yfov_deg: float = DEFAULT_YFOV_DEG, up=(0.0, 0.0, 1.0), floor: float | None = None) -> Cameras:
    """Candidate cameras from a spec: ``sphere:N``, ``hemisphere:N``, ``orbit:RINGSxN``,
    ``surface:N`` or a JSON path.

    ``sphere``/``hemisphere`` place cameras on a sphere around the bounding sphere (the
    hemisphere is the half above the centre along ``up``, for terrain) at the distance where the
    object fills the view, looking at its centre. ``orbit`` flies RINGS rings of N views about the
    ``up`` axis through the centre at that distance, as a structure scan does: from level with the
    centre, or from height ``floor`` along ``up`` when that is higher, up to 60 degrees above the
    horizon, each view looking at the centre with its image upright. ``surface`` stands off along
    the normals of N area-weighted sampled faces (seed 0) and looks back at them; normals are
    flipped to point away from the mesh centre, since real meshes have unreliable winding.
    """
    if spec.partition(":")[0] not in GENERATORS and Path(spec).suffix.lower() == ".json":
        return load_json(spec)
    kind, n = parse_generator(spec)
    if not MIN_YFOV_DEG <= yfov_deg <= MAX_YFOV_DEG:
        raise CameraError(f"must lie in [{MIN_YFOV_DEG:g}, {MAX_YFOV_DEG:g}] degrees", "yfov_deg")
    yfov = np.radians(yfov_deg)
    center, radius = mesh.bounding_sphere
    radius = max(radius, 1e-9)
    if kind == "surface":
        rng = np.random.default_rng(0)
        areas = np.where(mesh.degenerate, 0.0, mesh.face_areas)
        faces = rng.choice(mesh.n_faces, size=n, p=areas / areas.sum())
        normal = mesh.face_normals[faces]
        outward = np.sum((mesh.face_centers[faces] - center) * normal, axis=1) < 0
        normal[outward] *= -1.0
        standoff = 0.5 * radius
        pos = mesh.face_centers[faces] + standoff * normal
        return make(pos, -normal, yfov=yfov, znear=1e-3 * radius, zfar=standoff + 2.5 * radius,
                    width=width, height=height)
    up = np.asarray(up, dtype=np.float64)
    fov = min(yfov, 2.0 * np.arctan(np.tan(0.5 * yfov) * width / height))
    dist = 1.05 * radius / np.sin(0.5 * fov)
    cam_up = None
    if kind == "orbit":
        rings, per_ring = (int(x) for x in spec.partition(":")[2].split("x"))
        lowest = 0.0 if floor is None else np.arcsin(np.clip((floor - center @ up) / dist, -1.0, 1.0))
        lowest = min(max(lowest, 0.0), np.radians(ORBIT_TOP_DEG))
        elevation = lowest + (np.arange(rings) + 0.5) * (np.radians(ORBIT_TOP_DEG) - lowest) / rings
        a = np.cross(up, [1.0, 0.0, 0.0] if abs(up[0]) < 0.9 else [0.0, 1.0, 0.0])
        a /= np.linalg.norm(a)
        b = np.cross(up, a)
        az = 2 * np.pi * (np.arange(per_ring)[None, :] + 0.5 * (np.arange(rings)[:, None] % 2)) / per_ring
        e = elevation[:, None]
        dirs = ((np.cos(e) * np.cos(az))[..., None] * a + (np.cos(e) * np.sin(az))[..., None] * b
                + np.sin(e)[..., None] * up).reshape(-1, 3)
        cam_up = np.tile(up, (len(dirs), 1))
    else:
        dirs = fibonacci_sphere(2 * n if kind == "hemisphere" else n)
        if kind == "hemisphere":
            dirs = dirs[dirs @ up > 0][:n]
    return make(center + dist * dirs, -dirs, cam_up, yfov=yfov, znear=max(dist - radius, 1e-3 * radius) * 0.5,
                zfar=(dist + radius) * 1.01, width=width, height=height)


#: Elevation of the top ring of ``orbit:RINGSxN``, in degrees above the horizon.
ORBIT_TOP_DEG = 60.0


_GENERATOR = re.compile(r"(sphere|hemisphere|surface):([0-9]{1,9})|(orbit):([0-9]{1,5})x([0-9]{1,9})")


def parse_generator(spec: str) -> tuple[str, int]:
    """``sphere:N`` | ``hemisphere:N`` | ``surface:N`` | ``orbit:RINGSxN`` -> (kind, cameras), the
    number of cameras in [1, MAX_CAMERAS].

    Raises
    ------
    CameraError
        Anything else, a file name included.
    """
    match = _GENERATOR.fullmatch(spec) if isinstance(spec, str) else None
    if match is None:
        raise CameraError("expected sphere:N, hemisphere:N, surface:N or orbit:RINGSxN (whole numbers)")
    if match.group(3):
        kind, n = "orbit", int(match.group(4)) * int(match.group(5))
    else:
        kind, n = match.group(1), int(match.group(2))
    if not 1 <= n <= MAX_CAMERAS:
        raise CameraError(f"the camera count must be in [1, {MAX_CAMERAS}], got {n}")
    return kind, n


def load_json(path) -> Cameras:
    """Read user cameras (schema in docs/formats.md).

    ``{"width": 640, "height": 480, "yfov_deg": 60, "cameras": [{"position": [x, y, z],
    "look_at": [x, y, z] | "forward": [x, y, z], "up": [x, y, z], "yfov_deg": 60,
    "znear": 0.01, "zfar": 1000}]}``; per-camera fields override the top-level ones.
    """
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError) as exc:
        raise CameraError(f"cannot read camera file {path}: {exc}") from None
    return from_dict(doc)


def from_document(doc: dict, width: int, height: int, yfov_deg: float) -> Cameras:
    """:func:`from_dict`, with the image size and field of view that ``doc`` leaves out given here
    (a job's ``width``, ``height`` and ``yfov_deg``)."""
    return from_dict({"width": width, "height": height, "yfov_deg": yfov_deg, **doc})


def from_dict(doc: dict) -> Cameras:
    """Build cameras from the JSON schema of :func:`load_json`.

    Raises
    ------
    CameraError
        ``field`` names the entry, e.g. ``cameras[3].znear``.
    """
    if not isinstance(doc, dict) or not isinstance(doc.get("cameras"), list):
        raise CameraError('camera JSON must be an object with a "cameras" list')
    cams = doc["cameras"]
    if not cams:
        raise CameraError("the camera set is empty")
    if len(cams) > MAX_CAMERAS:
        raise CameraError(f"{len(cams)} cameras exceeds the limit of {MAX_CAMERAS}")
    width, height = (_number(doc, key, default, key, integer=True, low=1, high=MAX_IMAGE_SIDE)
                     for key, default in (("width", DEFAULT_WIDTH), ("height", DEFAULT_HEIGHT)))
    top = {key: _number(doc, key, default, key, low=low, high=high) for key, default, low, high in (
        ("yfov_deg", DEFAULT_YFOV_DEG, MIN_YFOV_DEG, MAX_YFOV_DEG), ("znear", 1e-2, MIN_ZNEAR, MAX_ZFAR),
        ("zfar", 1e3, MIN_ZNEAR, MAX_ZFAR))}
    pos, fwd, ups, yfov, znear, zfar = [], [], [], [], [], []
    for i, c in enumerate(cams):
        where = f"cameras[{i}]"
        if not isinstance(c, dict):
            raise CameraError("expected an object with position and look_at or forward", where)
        p = _point(c, "position", where)
        if "look_at" in c:
            f = np.subtract(_point(c, "look_at", where), p)
            if not np.any(f):
                raise CameraError("look_at must differ from position", f"{where}.look_at")
        elif "forward" not in c:
            raise CameraError("needs look_at or forward (three numbers)", f"{where}.forward")
        else:
            f = np.asarray(_point(c, "forward", where))
            if not np.any(f):
                raise CameraError("must not be zero", f"{where}.forward")
        pos.append(p)
        fwd.append(f)
        ups.append(None if c.get("up") is None else _point(c, "up", where))
        yfov.append(_number(c, "yfov_deg", top["yfov_deg"], f"{where}.yfov_deg", low=MIN_YFOV_DEG, high=MAX_YFOV_DEG))
        znear.append(_number(c, "znear", top["znear"], f"{where}.znear", low=MIN_ZNEAR, high=MAX_ZFAR))
        zfar.append(_number(c, "zfar", top["zfar"], f"{where}.zfar", low=MIN_ZNEAR, high=MAX_ZFAR))
        if zfar[-1] <= znear[-1]:
            raise CameraError(f"must exceed znear ({znear[-1]:g}), got {zfar[-1]:g}", f"{where}.zfar")
    fwd = np.array(fwd, dtype=np.float64)
    up = None if all(u is None for u in ups) else np.array(
        [u if u is not None else d for u, d in zip(ups, _default_up(fwd), strict=True)], dtype=np.float64)
    return make(pos, fwd, up, np.radians(yfov), znear, zfar, width, height)


def _number(d: dict, key: str, default, field: str, integer: bool = False, low=-math.inf, high=math.inf):
    """``d[key]`` (or ``default`` when absent) checked to be a number in [low, high]."""
    v = d.get(key, default)
    if not ((is_int(v) if integer else is_real(v)) and math.isfinite(v) and low <= v <= high):
        what = "an integer" if integer else "a number"
        raise CameraError(f"expected {what} in [{_g(low)}, {_g(high)}], got {_shown(v)}", field)
    return int(v) if integer else float(v)


def _point(d: dict, key: str, where: str) -> list[float]:
    """``d[key]`` checked to be three finite numbers of magnitude at most :data:`MAX_COORD`."""
    v = d.get(key)
    if not (isinstance(v, (list, tuple)) and len(v) == 3 and all(
            is_real(x) and math.isfinite(x) and abs(x) <= MAX_COORD for x in v)):
        what = "missing" if v is None else "got values out of that range" if isinstance(v, (list, tuple)) and \
            len(v) == 3 else f"got {_shown(v)}"
        raise CameraError(f"expected three finite numbers x, y, z within ±{_g(MAX_COORD)} ({what})", f"{where}.{key}")
    return [float(x) for x in v]


def _g(x: float) -> str:
    """``1e9`` rather than Python's ``1e+09`` in messages."""
    return re.sub(r"e\+?(-?)0*(\d)", r"e\1\2", f"{x:g}")


def _shown(v) -> str:
    """A short, repr-free description of a bad value for messages."""
    if isinstance(v, (list, tuple)):
        return f"a list of {len(v)} values"
    if isinstance(v, bool) or not isinstance(v, (numbers.Real, str)):
        return f"a {type(v).__name__}" if not isinstance(v, bool) else "a boolean"
    text = f"{v:g}" if isinstance(v, numbers.Real) else f'"{v[:20]}"'
    return text if len(text) <= 24 else text[:24] + "..."


def to_dict(cams: Cameras) -> dict:
    """The JSON schema of :func:`load_json` (explicit forward and up)."""
    return {
        "width": cams.width,
        "height": cams.height,
        "cameras": [
            {
                "position": cams.position[i].tolist(),
                "forward": cams.forward[i].tolist(),
                "up": cams.up[i].tolist(),
                "yfov_deg": float(np.degrees(cams.yfov[i])),
                "znear": float(cams.znear[i]),
                "zfar": float(cams.zfar[i]),
            }
            for i in range(len(cams))
        ],
    }
