"""Views x faces visibility matrices: computing, thresholding, caching, the .npz format.

The matrix holds, for each candidate view and face, the number of pixels in which the face
is the nearest surface. Documented in docs/formats.md; readable with numpy alone.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from . import cameras as cam
from .errors import InvalidInputError
from .mesh import Mesh, from_arrays

FORMAT_VERSION = 1


@dataclass(frozen=True)
class Settings:
    """What decides whether a rendered face counts as seen.

    ``min_pixels``: at least this many pixels; ``max_range``: face centroid within this
    distance of the camera; ``max_incidence_deg``: angle between the viewing ray and the face
    normal (either side) at most this. ``None`` disables a limit.
    """

    min_pixels: int = 1
    max_range: float | None = None
    max_incidence_deg: float | None = None

    def __post_init__(self):
        if not (isinstance(self.min_pixels, (int, np.integer)) and self.min_pixels >= 1):
            raise InvalidInputError(f"must be an integer >= 1, got {self.min_pixels!r}", "min_pixels")
        if self.max_range is not None and not (np.isfinite(self.max_range) and self.max_range > 0):
            raise InvalidInputError(f"must be positive, got {self.max_range!r}", "max_range")
        if self.max_incidence_deg is not None and not 0 < self.max_incidence_deg <= 90:
            raise InvalidInputError(f"must lie in (0, 90], got {self.max_incidence_deg!r}", "max_incidence_deg")


@dataclass(eq=False)
class Visibility:
    """A visibility matrix and what it was computed from.

    Parameters
    ----------
    mesh : Mesh
    cameras : Cameras
    pixels : (V, F) scipy.sparse.csr_matrix of int32
        Pixel count per view and face, thresholded by ``settings``.
    """

    mesh: Mesh
    cameras: cam.Cameras
    pixels: sp.csr_matrix
    settings: Settings = field(default_factory=Settings)

    @property
    def n_views(self) -> int:
        return self.pixels.shape[0]

    def seen(self) -> sp.csr_matrix:
        """(V, F) boolean CSR: the face sets observed by each view."""
        m = self.pixels.copy()
        m.data = np.ones_like(m.data, dtype=bool)
        return m

    def faces_per_view(self) -> np.ndarray:
        """(V,) number of faces each view sees."""
        return np.diff(self.pixels.indptr)


def compute(mesh: Mesh, cameras: cam.Cameras, settings: Settings = Settings(),
            progress: Callable[[int, int], None] | None = None) -> Visibility:
    """Render every view and collect which faces it sees.

    Parameters
    ----------
    progress : callable(done, total), optional
        Called after each view; raising from it (e.g. :class:`viewplan.errors.Cancelled`)
        stops the work.
    """
    from .render import IdRenderer

    indptr, indices, data = [0], [], []
    with IdRenderer(mesh, cameras.width, cameras.height) as renderer:
        for i in range(len(cameras)):
            counts = renderer.face_pixels(cameras, i)
            counts[mesh.degenerate] = 0  # zero-area faces never count as coverage
            faces = np.flatnonzero(counts >= settings.min_pixels)
            faces = faces[_within_limits(mesh, cameras, i, faces, settings)]
            indices.append(faces)
            data.append(counts[faces].astype(np.int32))
            indptr.append(indptr[-1] + len(faces))
            if progress is not None:
                progress(i + 1, len(cameras))
    pixels = sp.csr_matrix(
        (np.concatenate(data), np.concatenate(indices), np.asarray(indptr)),
        shape=(len(cameras), mesh.n_faces),
    )
    return Visibility(mesh, cameras, pixels, settings)


def _within_limits(mesh: Mesh, cameras: cam.Cameras, i: int, faces: np.ndarray, s: Settings) -> np.ndarray:
    keep = np.ones(len(faces), dtype=bool)
    if s.max_range is None and s.max_incidence_deg is None:
        return keep
    ray = mesh.face_centers[faces] - cameras.position[i]
    dist = np.linalg.norm(ray, axis=1)
    if s.max_range is not None:
        keep &= dist <= s.max_range
    if s.max_incidence_deg is not None:
        cos = np.abs(np.sum(ray * mesh.face_normals[faces], axis=1)) / np.maximum(dist, 1e-300)
        keep &= cos >= np.cos(np.radians(s.max_incidence_deg)) - 1e-12
    return keep


def cache_key(mesh: Mesh, cameras: cam.Cameras, settings: Settings) -> str:
    doc = json.dumps([FORMAT_VERSION, mesh.hash, cameras.hash, settings.__dict__], sort_keys=True)
    return hashlib.sha256(doc.encode()).hexdigest()


def default_cache_dir() -> Path:
    return Path(os.environ.get("VIEWPLAN_CACHE_DIR", Path.home() / ".cache" / "viewplan"))


def cached(mesh: Mesh, cameras: cam.Cameras, settings: Settings = Settings(),
           cache_dir: Path | None = None, progress=None) -> Visibility:
    """:func:`compute`, memoised on disk by mesh hash + camera hash + settings."""
    path = Path(cache_dir or default_cache_dir()) / "visibility" / f"{cache_key(mesh, cameras, settings)}.npz"
    if path.is_file():
        try:
            return load(path)
        except InvalidInputError:
            path.unlink(missing_ok=True)  # a damaged cache entry is recomputed, never served
    vis = compute(mesh, cameras, settings, progress)
    save(vis, path)
    return vis


def save(vis: Visibility, path) -> None:
    """Write the .npz interchange format atomically (temp file + rename)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    c, m, s = vis.cameras, vis.mesh, vis.settings
    arrays = dict(
        format_version=np.int64(FORMAT_VERSION),
        vertices=m.vertices, faces=m.faces, face_areas=m.face_areas, mesh_name=np.str_(m.name),
        mesh_hash=np.str_(m.hash), camera_hash=np.str_(c.hash),
        cam_position=c.position, cam_forward=c.forward, cam_up=c.up, yfov=c.yfov,
        width=np.int64(c.width), height=np.int64(c.height), znear=c.znear, zfar=c.zfar,
        vis_indptr=vis.pixels.indptr.astype(np.int64), vis_indices=vis.pixels.indices.astype(np.int64),
        vis_pixels=vis.pixels.data.astype(np.int32),
        min_pixels=np.int64(s.min_pixels),
        max_range=np.float64(np.nan if s.max_range is None else s.max_range),
        max_incidence_deg=np.float64(np.nan if s.max_incidence_deg is None else s.max_incidence_deg),
    )
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez_compressed(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def load(path) -> Visibility:
    """Read a visibility .npz written by :func:`save` (or by another tool following docs/formats.md).

    Raises
    ------
    InvalidInputError
        Unreadable file, missing keys, or inconsistent shapes.
    """
    try:
        with np.load(path, allow_pickle=False) as z:
            d = {k: z[k] for k in z.files}
    except Exception as exc:
        raise InvalidInputError(f"cannot read visibility file {path}: {exc}", "visibility") from None
    required = ("vertices", "faces", "cam_position", "cam_forward", "cam_up", "yfov", "width", "height",
                "znear", "zfar", "vis_indptr", "vis_indices", "vis_pixels")
    missing = [k for k in required if k not in d]
    if missing:
        raise InvalidInputError(f"{path} lacks keys {missing}", "visibility")
    mesh = from_arrays(d["vertices"], d["faces"], name=str(d.get("mesh_name", Path(path).stem)))
    cameras = cam.make(d["cam_position"], d["cam_forward"], d["cam_up"], d["yfov"], d["znear"], d["zfar"],
                       int(d["width"]), int(d["height"]))
    if np.allclose(cameras.forward, d["cam_forward"], atol=1e-12) and np.allclose(cameras.up, d["cam_up"], atol=1e-12):
        # already normalised: keep the stored bits, so the camera hash survives the round trip
        cameras = cam.Cameras(*(np.asarray(d[k], dtype=np.float64) for k in ("cam_position", "cam_forward", "cam_up")),
                              cameras.yfov, cameras.znear, cameras.zfar, cameras.width, cameras.height)
    v, f = len(cameras), mesh.n_faces
    indptr, indices = d["vis_indptr"], d["vis_indices"]
    if indptr.shape != (v + 1,) or indptr[0] != 0 or indptr[-1] != len(indices) or len(indices) != len(
            d["vis_pixels"]) or np.any(np.diff(indptr) < 0) or (len(indices) and (
            indices.min() < 0 or indices.max() >= f)):
        raise InvalidInputError(f"{path}: the CSR matrix does not match {v} views x {f} faces", "visibility")
    pixels = sp.csr_matrix((d["vis_pixels"].astype(np.int32), indices, indptr), shape=(v, f))
    pixels.sum_duplicates()
    settings = Settings(
        int(d.get("min_pixels", 1)),
        None if np.isnan(d.get("max_range", np.nan)) else float(d["max_range"]),
        None if np.isnan(d.get("max_incidence_deg", np.nan)) else float(d["max_incidence_deg"]),
    )
    return Visibility(mesh, cameras, pixels, settings)
