"""Triangle meshes: loading, validation, and derived arrays (areas, edges, incidence).

Face indices are the input file's, everywhere: nothing here reorders, merges or drops
faces. Degenerate (zero-area) faces stay in place, are reported, and take no part in the
edge incidence, so they never count as coverage or boundary.
"""

from __future__ import annotations

import functools
import hashlib
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from .errors import MeshError

#: Face IDs are rendered as 24-bit colours with 0 meaning background.
MAX_FACES = 2**24 - 2
TEXT_SUFFIXES = (".obj", ".off")
SUPPORTED_SUFFIXES = (".obj", ".ply", ".stl", ".off", ".glb", ".gltf")


def frozen(a: np.ndarray) -> np.ndarray:
    """Mark ``a`` read-only and return it: cached and shared arrays must never change under a hash."""
    a.flags.writeable = False
    return a


def readonly(method):
    """``cached_property`` whose array value is read-only."""
    @functools.wraps(method)
    def compute(self):
        return frozen(method(self))

    return cached_property(compute)


@dataclass(frozen=True, eq=False)
class Mesh:
    """A validated triangle mesh; build it with :func:`from_arrays`, which copies the arrays and
    makes them read-only, so the hash and every cached array stay true to the data.

    Parameters
    ----------
    vertices : (n, 3) float64, read-only
    faces : (F, 3) int64, read-only
    name : str
        Display name (file stem or generator name).
    source : str
        The file name it was read from ('' for arrays): its format says which way is up
        (:mod:`viewplan.scene`).
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "mesh"
    source: str = ""

    @cached_property
    def hash(self) -> str:
        """sha256 of the vertex and face arrays: the cache key of everything derived."""
        h = hashlib.sha256()
        h.update(np.ascontiguousarray(self.vertices, dtype="<f8").tobytes())
        h.update(np.ascontiguousarray(self.faces, dtype="<i8").tobytes())
        return h.hexdigest()

    @property
    def n_faces(self) -> int:
        return len(self.faces)

    @readonly
    def triangles(self) -> np.ndarray:
        """(F, 3, 3) float64 corner positions."""
        return self.vertices[self.faces]

    @readonly
    def face_areas(self) -> np.ndarray:
        """(F,) float64 triangle areas."""
        t = self.triangles
        return 0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1)

    @readonly
    def face_normals(self) -> np.ndarray:
        """(F, 3) float64 unit normals by winding; zero for degenerate faces."""
        t = self.triangles
        n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)

    @readonly
    def face_centers(self) -> np.ndarray:
        """(F, 3) float64 centroids."""
        return self.triangles.mean(axis=1)

    @readonly
    def degenerate(self) -> np.ndarray:
        """(F,) bool: faces whose area is zero relative to the mesh scale."""
        scale = max(float(np.ptp(self.vertices, axis=0).max()), 1e-300)
        return self.face_areas <= 1e-14 * scale * scale

    @readonly
    def nondegenerate_faces(self) -> np.ndarray:
        """(k,) int64 indices of the faces with non-zero area."""
        return np.flatnonzero(~self.degenerate)

    @cached_property
    def _edge_data(self) -> tuple[np.ndarray, np.ndarray]:
        good = np.flatnonzero(~self.degenerate)
        f = self.faces[good]
        pairs = np.sort(np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1), axis=2).reshape(-1, 2)
        n = np.int64(max(len(self.vertices), 1))
        # one int64 key per sorted pair orders them as the pairs would sort, at a 1-D sort's speed
        keys, inverse = np.unique(pairs[:, 0].astype(np.int64) * n + pairs[:, 1], return_inverse=True)
        edges = np.stack([keys // n, keys % n], axis=1)
        face_edges = np.full((self.n_faces, 3), -1, dtype=np.int64)
        face_edges[good] = inverse.reshape(-1, 3)
        return frozen(edges), frozen(face_edges)

    @property
    def edges(self) -> np.ndarray:
        """(E, 2) int64 unique undirected edges (sorted vertex pairs) of non-degenerate faces."""
        return self._edge_data[0]

    @property
    def face_edges(self) -> np.ndarray:
        """(F, 3) int64 edge id of each face side; -1 rows for degenerate faces."""
        return self._edge_data[1]

    @readonly
    def edge_lengths(self) -> np.ndarray:
        """(E,) float64."""
        v = self.vertices[self.edges]
        return np.linalg.norm(v[:, 1] - v[:, 0], axis=1)

    @readonly
    def edge_face_count(self) -> np.ndarray:
        """(E,) int64 number of non-degenerate faces on each edge (1 border, 2 manifold, >2 non-manifold)."""
        fe = self.face_edges[~self.degenerate].ravel()
        return np.bincount(fe, minlength=len(self.edges)).astype(np.int64)

    @cached_property
    def bounding_sphere(self) -> tuple[np.ndarray, float]:
        """Centre (3,) of the axis-aligned bounding box and the radius enclosing all vertices."""
        used = self.vertices[np.unique(self.faces)]
        center = 0.5 * (used.min(axis=0) + used.max(axis=0))
        return center, float(np.linalg.norm(used - center, axis=1).max())

    def summary(self) -> dict:
        """Counts a user wants to see before planning."""
        count = self.edge_face_count
        return {
            "name": self.name,
            "vertices": len(self.vertices),
            "faces": self.n_faces,
            "degenerate_faces": int(self.degenerate.sum()),
            "area": float(self.face_areas.sum()),
            "edges": len(self.edges),
            "border_edges": int((count == 1).sum()),
            "non_manifold_edges": int((count > 2).sum()),
            "hash": self.hash,
        }


def from_arrays(vertices, faces, name: str = "mesh", max_faces: int = MAX_FACES, source: str = "") -> Mesh:
    """Validate raw arrays and build a :class:`Mesh`.

    Parameters
    ----------
    vertices : (n, 3) array_like of float
    faces : (F, 3) array_like of int
    max_faces : int
        Refuse larger meshes (the renderer's ID encoding caps it at ``MAX_FACES``).

    Raises
    ------
    MeshError
        Empty, non-finite vertices, non-triangles, out-of-range indices, too large.
    """
    try:
        v = np.array(vertices, dtype=np.float64)  # copies: the caller keeps its arrays, we keep ours
        f = np.array(faces)
    except (TypeError, ValueError) as exc:
        raise MeshError(f"vertices/faces are not numeric arrays ({exc})") from None
    if v.ndim != 2 or v.shape[1] != 3:
        raise MeshError(f"vertices must have shape (n, 3), got {v.shape}", "mesh.vertices")
    if f.ndim != 2 or f.shape[1] != 3:
        raise MeshError(f"faces must be triangles with shape (F, 3), got {f.shape}", "mesh.faces")
    if len(v) == 0 or len(f) == 0:
        raise MeshError(f"mesh is empty ({len(v)} vertices, {len(f)} faces)")
    if not np.issubdtype(f.dtype, np.integer):
        if not np.all(np.isfinite(f)) or np.any(f != np.round(f)):
            raise MeshError("face indices must be integers", "mesh.faces")
    f = f.astype(np.int64)
    if len(f) > min(max_faces, MAX_FACES):
        raise MeshError(f"{len(f)} faces exceeds the limit of {min(max_faces, MAX_FACES)}")
    bad = ~np.isfinite(v).all(axis=1)
    if bad.any():
        raise MeshError(
            f"{int(bad.sum())} vertices are not finite (NaN or inf), first at index {int(np.argmax(bad))}",
            "mesh.vertices",
        )
    if f.min() < 0 or f.max() >= len(v):
        raise MeshError(
            f"face indices must lie in [0, {len(v) - 1}], found [{int(f.min())}, {int(f.max())}]",
            "mesh.faces",
        )
    mesh = Mesh(frozen(v), frozen(f), name, source)
    if mesh.degenerate.all():
        raise MeshError("every face is degenerate (zero area)")
    return mesh


def load(path, max_faces: int = MAX_FACES, name: str | None = None) -> Mesh:
    """Load OBJ/PLY/STL/OFF/GLB with trimesh, flatten a scene, keep the file's face order.

    ``name`` is how messages name the file (default: its file name), so a server can name the
    client's file rather than its own copy. Text formats (OBJ, OFF) may be UTF-8 or Latin-1.

    Raises
    ------
    MeshError
        Missing, unreadable, unsupported or invalid file.
    """
    import io

    import trimesh

    path = Path(path)
    label = name or path.name
    if not path.is_file():
        raise MeshError(f"no such file: {label}")
    suffix = path.suffix.lower()
    if suffix not in SUPPORTED_SUFFIXES:
        raise MeshError(f"unsupported format {suffix!r}; use one of {', '.join(SUPPORTED_SUFFIXES)}")
    try:
        if suffix in TEXT_SUFFIXES:  # decode here: trimesh guesses other encodings with an optional package
            raw = path.read_bytes()
            try:
                text = raw.decode("utf-8")
            except UnicodeDecodeError:
                text = raw.decode("latin-1")  # every byte is a character: comments never stop a load
            loaded = trimesh.load(io.BytesIO(text.encode("utf-8")), file_type=suffix[1:], process=False)
        else:
            loaded = trimesh.load(str(path), process=False)
    except Exception as exc:  # trimesh raises many unrelated types on bad files
        raise MeshError(f"cannot read {label}: not a valid {suffix[1:].upper()} file ({_reason(exc)})") from None
    if isinstance(loaded, trimesh.Scene):
        if not loaded.geometry:
            raise MeshError(f"{label} holds no geometry")
        loaded = loaded.to_mesh()
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshError(f"{label} holds no triangles")
    return from_arrays(loaded.vertices, loaded.faces, name=Path(label).stem, max_faces=max_faces, source=label)


def _reason(exc: Exception) -> str:
    """A parser's complaint without file paths or Python reprs."""
    if isinstance(exc, ImportError):  # trimesh's fallback decoder for undecodable text
        return "unrecognised content"
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    text = re.sub(r"(/[^\s:'\"]+)+", "<file>", text)
    return text[:160]


def from_trimesh(tm, name: str = "mesh") -> Mesh:
    """Wrap a ``trimesh.Trimesh`` (validated, face order kept)."""
    return from_arrays(tm.vertices, tm.faces, name=name)


def builtin(name: str = "two-boxes") -> Mesh:
    """Small generated meshes for the demo and tests (no files needed).

    ``two-boxes``: a ground plate with two boxes on it, with occlusion and concavities;
    ``sphere``: an icosphere; ``box``: a unit cube.
    """
    import trimesh

    if name == "box":
        return from_trimesh(trimesh.creation.box(), "box")
    if name == "sphere":
        return from_trimesh(trimesh.creation.icosphere(subdivisions=3), "sphere")
    if name == "two-boxes":
        parts = [
            trimesh.creation.box(extents=(4.0, 3.0, 0.2)),
            trimesh.creation.box(extents=(1.0, 1.0, 1.5), transform=_translate(-0.9, 0.0, 0.85)),
            trimesh.creation.box(extents=(0.8, 1.6, 0.8), transform=_translate(1.0, 0.3, 0.5)),
        ]
        parts = [p.subdivide().subdivide() for p in parts]
        return from_trimesh(trimesh.util.concatenate(parts), "two-boxes")
    raise MeshError(f"unknown built-in mesh {name!r}; use two-boxes, sphere or box")


def _translate(x: float, y: float, z: float) -> np.ndarray:
    t = np.eye(4)
    t[:3, 3] = (x, y, z)
    return t
