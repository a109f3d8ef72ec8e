"""Triangulation angles (``--triangulation-angle MIN,MAX``): two images reconstruct a face only when
the rays from it to the two cameras meet at an angle in the range (photogrammetry: 5-15 degrees is
common; too small, and depth is ill-conditioned, too large, and the images match poorly).

With ``k`` views per face, a face counts as covered when ``k`` selected views see it (all its
candidates when fewer see it) and two of them triangulate it. A face that no two candidates
triangulate cannot be covered: coverage is relative to the faces that some two candidates
triangulate (as it is relative to the faces some candidate sees), and the plan's trace counts the
others.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._kernels import add_paired_view, pairable_entries
from .coverage import Instance, relative_to, requirement
from .errors import InvalidInputError
from .mesh import frozen


@dataclass(frozen=True, eq=False)
class Pairs:
    """Which candidates triangulate each face, face by face in :attr:`Instance.face_views` order.

    Attributes
    ----------
    angle_deg : (2,) the range, degrees
    indptr : (F + 1,) int64, views : (nnz,) int64
        The candidates that see each face, ascending.
    faces : (nnz,) int64
        The face of each entry.
    dirs : (nnz, 3) float64
        Unit vectors from each face's centroid to each of those cameras.
    pairable : (nnz,) bool
        The candidate has a partner in range for that face.
    n_pairs : int
        Pairs of a face's candidates in range, over all faces.
    has_pair : (F,) bool
        Some two candidates triangulate the face: the faces a plan can cover.
    coverable_area : float, n_coverable : int
        Their area and number.
    """

    angle_deg: tuple[float, float]
    indptr: np.ndarray
    views: np.ndarray
    faces: np.ndarray
    dirs: np.ndarray
    pairable: np.ndarray
    n_pairs: int
    has_pair: np.ndarray
    coverable_area: float
    n_coverable: int

    @property
    def cosines(self) -> tuple[float, float]:
        return _cosines(*self.angle_deg)


def _cosines(lo: float, hi: float) -> tuple[float, float]:
    """Cosines of the largest and of the smallest angle, degrees: the range as the kernels test it."""
    return float(np.cos(np.radians(hi))), float(np.cos(np.radians(lo)))


def pairs(instance: Instance, positions: np.ndarray, angle_deg) -> Pairs:
    """The triangulation structure of an instance for camera ``positions`` (V, 3) and an angle range
    ``(min, max)`` in degrees; raises :class:`viewplan.errors.InvalidInputError` when no two
    candidates triangulate any face."""
    indptr, views = instance.face_views
    indptr, views = np.asarray(indptr, dtype=np.int64), np.asarray(views, dtype=np.int64)
    faces = np.repeat(np.arange(len(indptr) - 1), np.diff(indptr))
    d = np.asarray(positions, dtype=np.float64)[views] - instance.mesh.face_centers[faces]
    d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-300)
    lo, hi = float(angle_deg[0]), float(angle_deg[1])
    pairable = np.zeros(len(views), dtype=bool)
    n_pairs = pairable_entries(indptr, d, *_cosines(lo, hi), pairable)
    has_pair = np.zeros(len(indptr) - 1, dtype=bool)
    has_pair[faces[pairable]] = True
    if not has_pair.any():
        raise InvalidInputError(f"no two candidates see a face at {lo:g}-{hi:g} degrees apart: widen the range "
                                "or add cameras", "triangulation_angle")
    return Pairs((lo, hi), frozen(indptr), frozen(views), frozen(faces), frozen(d), frozen(pairable), int(n_pairs),
                 frozen(has_pair), float(instance.mesh.face_areas[has_pair].sum()), int(has_pair.sum()))


class PairCover:
    """The cover state of a set of views under the triangulation rule: (F,) ``counts``, (F,) bool
    ``paired`` (two selected views triangulate the face) and (nnz,) bool ``partnered`` (the
    candidate has a selected partner in range for that face)."""

    def __init__(self, instance: Instance, p: Pairs, k: int, views=()):
        self.instance, self.p = instance, p
        self.need = requirement(instance, k)
        self.counts = np.zeros(instance.mesh.n_faces, dtype=np.int64)
        self.paired = np.zeros(instance.mesh.n_faces, dtype=bool)
        self.partnered = np.zeros(len(p.views), dtype=bool)
        for v in views:
            self.add(v)

    def add(self, view: int) -> None:
        m = self.instance.seen
        add_paired_view(view, m.indices[m.indptr[view]:m.indptr[view + 1]], self.p.indptr, self.p.views,
                        self.p.dirs, *self.p.cosines, self.counts, self.partnered, self.paired)

    @property
    def done(self) -> np.ndarray:
        """(F,) bool: the faces covered."""
        return (self.counts >= self.need) & self.paired

    def coverage(self) -> float:
        """Relative to the faces a plan can cover (:attr:`Pairs.has_pair`)."""
        done = self.done
        return relative_to(self.p.coverable_area, self.p.n_coverable,
                           float(self.instance.mesh.face_areas[done].sum()), int(done.sum()))


def coverage(instance: Instance, p: Pairs, views, k: int) -> float:
    """Relative coverage of ``views`` under the triangulation rule."""
    views = list(views)
    return PairCover(instance, p, k, views).coverage() if views else 0.0
