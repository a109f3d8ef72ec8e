"""Views x faces visibility matrices: computing, thresholding, caching, the .npz format.

The matrix holds, for each candidate view and face, the number of pixels in which the face
is the nearest surface. Documented in docs/formats.md; readable with numpy alone.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import tempfile
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import scipy.sparse as sp

from . import cameras as cam
from . import solid
from .errors import InvalidInputError
from .mesh import Mesh, from_arrays, frozen
from .rules import Settings

#: 2: face ids as int32 (int64 past 2**31 faces), members stored uncompressed so that large arrays
#: are memory-mapped on load; version 1 files (int64 ids, compressed) still load.
FORMAT_VERSION = 2
#: How far in front of a centroid, in pixel footprints, a rendered face's plane may pass and still
#: count as the same surface (docs/planning.md).
SURFACE_SLACK_PX = 0.5
#: Meshes of this many faces or more are drawn with only the faces that can be nearest where
#: :func:`viewplan.solid.facing` allows it: a third off each view, where vertex work dominates the
#: render. The image is the same but for depth ties on silhouettes, which both-sided drawing gives
#: to either face (0.1% of the pairs on a 4K-face CAD mesh, enough to move a greedy plan at RCC
#: 1 by three views); smaller meshes keep it, so their matrices stay as they were.
CULL_MIN_FACES = 250_000
#: Fewer views than this are rendered in-process: spawning a GL process costs about a second.
MIN_VIEWS_PER_JOB = 24


@dataclass(eq=False)
class Visibility:
    """A visibility matrix and what it was computed from.

    Parameters
    ----------
    mesh : Mesh
    cameras : Cameras
    pixels : (V, F) scipy.sparse.csr_matrix of int32
        Pixel count per view and face for every (view, face) pair that counts as seen under
        ``settings``; a stored 0 means seen by the surface rule alone (a sub-pixel face).
    """

    mesh: Mesh
    cameras: cam.Cameras
    pixels: sp.csr_matrix
    settings: Settings = field(default_factory=Settings)

    @property
    def n_views(self) -> int:
        return self.pixels.shape[0]

    def seen(self) -> sp.csr_matrix:
        """(V, F) boolean CSR: the face sets observed by each view (sharing the face ids of
        :attr:`pixels`, which :func:`compute` and :func:`load` keep sorted and unique)."""
        m = self.pixels
        if not m.has_canonical_format:
            m = m.copy()
            m.sum_duplicates()
        return sp.csr_matrix((np.ones(m.nnz, dtype=bool), m.indices, m.indptr), shape=m.shape, copy=False)

    def faces_per_view(self) -> np.ndarray:
        """(V,) number of faces each view sees."""
        return np.diff(self.pixels.indptr)


def resolve_jobs(jobs: int | None, n_views: int) -> int:
    """Processes to render ``n_views`` with: ``jobs`` (``None``: all cores), capped by the work and
    by daemonic processes (a server worker), which may not start children."""
    import multiprocessing as mp

    if jobs is None:
        jobs = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    if not isinstance(jobs, (int, np.integer)) or isinstance(jobs, bool) or jobs < 1:
        raise InvalidInputError(f"must be an integer >= 1 (unset: all cores), got {jobs!r}", "jobs")
    if mp.current_process().daemon:
        return 1
    return max(1, min(int(jobs), n_views // MIN_VIEWS_PER_JOB))


def compute(mesh: Mesh, cameras: cam.Cameras, settings: Settings = Settings(),
            progress: Callable[[int, int], None] | None = None, jobs: int | None = 1, executor=None) -> Visibility:
    """Render every view and collect which faces it sees.

    Parameters
    ----------
    progress : callable(done, total), optional
        Called as views finish; raising from it (e.g. :class:`viewplan.errors.Cancelled`)
        stops the work.
    jobs : int or None
        Rendering processes, one GL context each (``None``: all cores). Rows are merged in camera
        order, so the result is identical for any value.
    executor : object, optional
        Renders chunks of cameras elsewhere instead (``viewplan_ray.RayExecutor``: a Ray cluster):
        ``executor.map(fn, args_list)`` yields ``(index, fn(*args))`` as tasks finish.
    """
    n = len(cameras)
    jobs = resolve_jobs(jobs, n)
    facing = solid.facing(mesh, cameras.position) if mesh.n_faces >= CULL_MIN_FACES else np.zeros(n, np.int8)
    with tempfile.TemporaryDirectory(prefix="viewplan-rows-") as tmp:
        rows = RowFiles(Path(tmp), n, progress)
        if executor is not None:
            _render_sharded(mesh, cameras, settings, facing, executor, rows)
        elif jobs == 1:
            _render_rows(mesh, cameras, settings, facing, 0, n, rows.put)
        else:
            _render_parallel(mesh, cameras, settings, facing, jobs, rows)
        pixels = rows.matrix(mesh.n_faces)
    return Visibility(mesh, cameras, pixels, settings)


class RowFiles:
    """Rows of the matrix as they are rendered, in any order, kept in files until :meth:`matrix`
    assembles them in camera order: the pairs are in memory once, in their final arrays."""

    def __init__(self, folder: Path, n_views: int, progress: Callable[[int, int], None] | None = None):
        self.folder, self.n_views, self.progress = folder, n_views, progress
        self.sizes = np.full(n_views, -1, dtype=np.int64)

    def put(self, first: int, rows: list[tuple[np.ndarray, np.ndarray]]) -> None:
        """Rows of views ``first, first + 1, ...``: (faces, pixel counts) each."""
        with open(self.folder / f"{first}.bin", "wb") as f:
            for faces, _ in rows:
                faces.tofile(f)
            for _, counts in rows:
                counts.tofile(f)
        self.sizes[first:first + len(rows)] = [len(faces) for faces, _ in rows]
        if self.progress is not None:
            self.progress(int((self.sizes >= 0).sum()), self.n_views)

    def matrix(self, n_faces: int) -> sp.csr_matrix:
        """(V, F) CSR int32 of every row put."""
        indptr = np.zeros(self.n_views + 1, dtype=np.int64)
        np.cumsum(self.sizes, out=indptr[1:])
        indices = np.empty(indptr[-1], dtype=_face_dtype(n_faces))
        data = np.empty(indptr[-1], dtype=np.int32)
        firsts = sorted(int(p.stem) for p in self.folder.glob("*.bin"))
        for first, stop in zip(firsts, [*firsts[1:], self.n_views], strict=True):
            a, b = indptr[first], indptr[stop]
            with open(self.folder / f"{first}.bin", "rb") as f:
                f.readinto(memoryview(indices[a:b]).cast("B"))
                f.readinto(memoryview(data[a:b]).cast("B"))
        return sp.csr_matrix((data, indices, indptr), shape=(self.n_views, n_faces), copy=False)


def _render_rows(mesh, cameras, settings, facing, start, stop, sink=None) -> list[tuple[np.ndarray, np.ndarray]]:
    """Rows (faces, pixel counts) of cameras ``start:stop``, each drawn with its ``facing``
    (:func:`viewplan.solid.facing`, (V,)); each is passed to ``sink(i, [row])`` as it is made
    instead, when given."""
    from .render import IdRenderer, pixel_counts

    rows = []
    face_type = _face_dtype(mesh.n_faces)
    with IdRenderer(mesh, cameras.width, cameras.height) as renderer:
        for i in range(start, stop):
            raw = renderer.raw_ids(cameras, i, int(facing[i]))
            counts = pixel_counts(raw, mesh.n_faces)
            counts[mesh.degenerate] = 0  # zero-area faces never count as coverage
            seen = counts >= settings.min_pixels
            if settings.mode == "surface":
                seen[surface_visible(mesh, cameras, i, raw)] = True
            faces = np.flatnonzero(seen)
            faces = faces[_within_limits(mesh, cameras, i, faces, settings)]
            row = (faces.astype(face_type), counts[faces].astype(np.int32))
            if sink is None:
                rows.append(row)
            else:
                sink(i, [row])
    return rows


def render_chunk(mesh, cameras, settings, facing, start: int, stop: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """Rows (faces, pixel counts) of cameras ``start:stop``: one task of a sharded render."""
    os.environ.setdefault("LP_NUM_THREADS", "1")
    return _render_rows(mesh, cameras, settings, facing, start, stop)


def _render_sharded(mesh, cameras, settings, facing, executor, rows: RowFiles):
    bounds = _chunks(len(cameras), max(8, -(-len(cameras) // 16)))
    for k, chunk in executor.map(render_chunk, [(mesh, cameras, settings, facing, a, b) for a, b in bounds]):
        rows.put(bounds[k][0], chunk)


def _chunks(n: int, size: int) -> list[tuple[int, int]]:
    return [(a, min(a + size, n)) for a in range(0, n, size)]


_WORKER: dict = {}


def _worker_init(mesh, cameras, settings, facing) -> None:
    # one rasteriser thread per process: the processes already fill the cores, and llvmpipe's own
    # threads would make them contend
    os.environ.setdefault("LP_NUM_THREADS", "1")
    _WORKER.update(mesh=mesh, cameras=cameras, settings=settings, facing=facing)


def _worker_chunk(start: int, stop: int):
    return _render_rows(_WORKER["mesh"], _WORKER["cameras"], _WORKER["settings"], _WORKER["facing"], start, stop)


def start_method() -> str:
    """How render processes start: ``fork`` where it is safe, so that a script without an
    ``if __name__ == "__main__":`` guard renders in parallel (``spawn`` runs the script again in every
    process); ``spawn`` once this process runs other threads or has made a GL context, which a fork
    would copy half-made."""
    import threading

    from . import render

    if sys.platform.startswith("linux") and threading.active_count() == 1 and not render.CONTEXT_MADE:
        return "fork"
    return "spawn"


def _render_parallel(mesh, cameras, settings, facing, jobs, rows: RowFiles):
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    n = len(cameras)
    # a few chunks per process, so the last ones balance, of at most 32 views, so a process holds
    # little before it hands its rows on
    bounds = _chunks(n, min(32, max(8, -(-n // (4 * jobs)))))
    with ProcessPoolExecutor(jobs, mp_context=mp.get_context(start_method()), initializer=_worker_init,
                             initargs=(mesh, cameras, settings, facing)) as pool:
        futures = {pool.submit(_worker_chunk, a, b): a for a, b in bounds}
        try:
            for f in as_completed(futures):
                rows.put(futures[f], f.result())
        except BaseException:
            pool.shutdown(wait=False, cancel_futures=True)
            raise


def surface_visible(mesh: Mesh, cameras: cam.Cameras, i: int, raw_ids: np.ndarray) -> np.ndarray:
    """Faces whose centroid camera ``i`` sees, tested against its rendered ID image.

    A centroid counts when it projects inside the image, lies between the clip planes, its own
    pixel is not background, and the segment from the camera to it passes through none of the
    faces rendered on the 2 x 2 pixel centres around it (exact ray-triangle tests). The rendered
    faces are the candidate occluders; testing their triangles rather than a depth sample makes
    the answer independent of where in the pixel the centroid falls and of the surface slope.

    Parameters
    ----------
    raw_ids : (H, W) uint32
        :meth:`viewplan.render.IdRenderer.raw_ids` of camera ``i`` (face + 1, row 0 at the bottom).

    Returns
    -------
    (k,) int64 face indices (degenerate faces excluded)
    """
    from ._surface import centroid_visible

    faces = mesh.nondegenerate_faces
    out = np.empty(len(faces), dtype=np.bool_)
    centroid_visible(mesh.face_centers, mesh.face_normals, faces, cameras.position[i],
                     np.ascontiguousarray(cameras.rotation(i)), float(np.tan(0.5 * cameras.yfov[i])),
                     float(cameras.znear[i]), float(cameras.zfar[i]), raw_ids, SURFACE_SLACK_PX, out)
    return faces[out]


def _within_limits(mesh: Mesh, cameras: cam.Cameras, i: int, faces: np.ndarray, s: Settings) -> np.ndarray:
    keep = np.ones(len(faces), dtype=bool)
    if s.max_range is None and s.max_incidence_deg is None and s.min_resolution is None:
        return keep
    ray = mesh.face_centers[faces] - cameras.position[i]
    dist = np.linalg.norm(ray, axis=1)
    cos = np.abs(np.sum(ray * mesh.face_normals[faces], axis=1)) / np.maximum(dist, 1e-300)
    if s.max_range is not None:
        keep &= dist <= s.max_range
    if s.max_incidence_deg is not None:
        keep &= cos >= np.cos(np.radians(s.max_incidence_deg)) - 1e-12
    if s.min_resolution is not None:
        focal_px = 0.5 * cameras.height / np.tan(0.5 * cameras.yfov[i])
        keep &= focal_px * cos / np.maximum(dist, 1e-300) >= s.min_resolution
    return keep


def cache_key(mesh: Mesh, cameras: cam.Cameras, settings: Settings) -> str:
    doc = json.dumps([FORMAT_VERSION, mesh.hash, cameras.hash, settings.__dict__], sort_keys=True)
    return hashlib.sha256(doc.encode()).hexdigest()


def default_cache_dir() -> Path:
    return Path(os.environ.get("VIEWPLAN_CACHE_DIR", Path.home() / ".cache" / "viewplan"))


def cache_path(mesh: Mesh, cameras: cam.Cameras, settings: Settings = Settings(),
               cache_dir: Path | None = None) -> Path:
    """Where :func:`cached` keeps the matrix of these inputs."""
    return Path(cache_dir or default_cache_dir()) / "visibility" / f"{cache_key(mesh, cameras, settings)}.npz"


def cached(mesh: Mesh, cameras: cam.Cameras, settings: Settings = Settings(),
           cache_dir: Path | None = None, progress=None, jobs: int | None = 1, executor=None) -> Visibility:
    """:func:`compute`, memoised on disk by mesh hash + camera hash + settings."""
    path = cache_path(mesh, cameras, settings, cache_dir)
    if path.is_file():
        try:
            return load(path)
        except InvalidInputError:
            path.unlink(missing_ok=True)  # a damaged cache entry is recomputed, never served
    vis = compute(mesh, cameras, settings, progress, jobs, executor)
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
        vis_indptr=vis.pixels.indptr.astype(np.int64), vis_indices=vis.pixels.indices.astype(_face_dtype(m.n_faces)),
        vis_pixels=vis.pixels.data.astype(np.int32),
        min_pixels=np.int64(s.min_pixels),
        max_range=np.float64(np.nan if s.max_range is None else s.max_range),
        max_incidence_deg=np.float64(np.nan if s.max_incidence_deg is None else s.max_incidence_deg),
        visibility=np.str_(s.mode),
        min_resolution=np.float64(np.nan if s.min_resolution is None else s.min_resolution),
    )
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp.npz")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **arrays)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _face_dtype(n_faces: int) -> type:
    return np.int32 if n_faces < np.iinfo(np.int32).max else np.int64


#: Members of at least this many bytes, stored uncompressed, are memory-mapped rather than read.
MMAP_BYTES = 1 << 24


def _read_npz(path) -> dict[str, np.ndarray]:
    """Every array of an ``.npz``; large uncompressed members are copy-on-write memory maps, so that
    what a planner never reads (the pixel counts) never comes into memory."""
    import zipfile

    out = {}
    with np.load(path, allow_pickle=False) as z, open(path, "rb") as raw:
        for info in z.zip.infolist():
            key = info.filename.removesuffix(".npy")
            if info.compress_type != zipfile.ZIP_STORED or info.file_size < MMAP_BYTES:
                out[key] = z[key]
                continue
            raw.seek(info.header_offset + 26)
            name_len, extra_len = np.frombuffer(raw.read(4), dtype="<u2")
            raw.seek(info.header_offset + 30 + int(name_len) + int(extra_len))
            fmt = np.lib.format
            header = {(1, 0): fmt.read_array_header_1_0, (2, 0): fmt.read_array_header_2_0}.get(fmt.read_magic(raw))
            if header is None:
                raise ValueError(f"{key} has an unknown .npy version")
            shape, fortran, dtype = header(raw)
            if dtype.hasobject:
                raise ValueError(f"{key} holds objects")
            out[key] = np.memmap(raw, dtype=dtype, mode="c", offset=raw.tell(), shape=shape,
                                 order="F" if fortran else "C")
    return out


def load(path) -> Visibility:
    """Read a visibility .npz written by :func:`save` (or by another tool following docs/formats.md).

    Raises
    ------
    InvalidInputError
        Unreadable file, missing keys, or inconsistent shapes.
    """
    try:
        d = _read_npz(path)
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
        cameras = cam.Cameras(*(frozen(np.array(d[k], dtype=np.float64)) for k in ("cam_position", "cam_forward",
                                                                                  "cam_up")),
                              cameras.yfov, cameras.znear, cameras.zfar, cameras.width, cameras.height)
    v, f = len(cameras), mesh.n_faces
    indptr, indices = d["vis_indptr"], d["vis_indices"]
    if indptr.shape != (v + 1,) or indptr[0] != 0 or indptr[-1] != len(indices) or len(indices) != len(
            d["vis_pixels"]) or np.any(np.diff(indptr) < 0) or (len(indices) and (
            indices.min() < 0 or indices.max() >= f)):
        raise InvalidInputError(f"{path}: the CSR matrix does not match {v} views x {f} faces", "visibility")
    pixels = sp.csr_matrix((d["vis_pixels"].astype(np.int32, copy=False), indices.astype(_face_dtype(f), copy=False),
                            indptr), shape=(v, f), copy=False)
    if not pixels.has_canonical_format:  # another tool's file: rows unsorted or with repeats
        pixels = pixels.copy()
        pixels.sum_duplicates()
    def optional(key):
        return None if np.isnan(d.get(key, np.nan)) else float(d[key])

    # files written before the surface rule existed carry no "visibility" key: they are pixel-ID matrices
    settings = Settings(int(d.get("min_pixels", 1)), optional("max_range"), optional("max_incidence_deg"),
                        str(d.get("visibility", "pixels")), optional("min_resolution"))
    return Visibility(mesh, cameras, pixels, settings)

