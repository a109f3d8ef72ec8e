"""Coverage model: covered area A(X), covered-boundary length L(X), the score f_λ (eq. 3),
and an incremental cover state that scores every candidate's union with sparse algebra.

Boundary rule. An edge with ``n`` incident (non-degenerate) faces of which ``c`` are covered
lies on the boundary of the covered set when ``0 < c < n`` (some but not all sides covered:
this covers manifold and non-manifold edges alike) or when ``n == c == 1`` (a covered
border edge of an open mesh).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from ._kernels import cover_area, cover_faces, edge_candidate_counts, edge_candidate_lists, row_sums, transpose
from .mesh import Mesh, frozen

#: Relative tolerances: a boundary length (of the mesh's total edge length) that is 0, and NBV
#: scores (of the best) that tie; ties break to the lowest index whatever the order views were added.
LENGTH_RTOL = 1e-9
SCORE_RTOL = 1e-9


def requirement(instance: Instance, k: int) -> np.ndarray:
    """(F,) views each face needs: k, or all the candidates that see it when fewer do (0 unseen)."""
    return np.minimum(k, instance.face_view_counts)


def on_boundary(covered_count: np.ndarray, face_count: np.ndarray) -> np.ndarray:
    """(E,) bool boundary indicator from covered and total incident-face counts."""
    return (covered_count > 0) & ((covered_count < face_count) | (face_count == 1))


def edge_covered_counts(mesh: Mesh, covered: np.ndarray) -> np.ndarray:
    """(E,) int64 number of covered faces on each edge; ``covered`` is an (F,) bool mask."""
    fe = mesh.face_edges[covered & ~mesh.degenerate].ravel()
    return np.bincount(fe, minlength=len(mesh.edges))


def boundary_edges(mesh: Mesh, covered: np.ndarray) -> np.ndarray:
    """(E,) bool: bd(X) for the face set given as an (F,) bool mask."""
    return on_boundary(edge_covered_counts(mesh, covered), mesh.edge_face_count)


def area(mesh: Mesh, covered: np.ndarray) -> float:
    """A(X): total area of the covered faces."""
    return float(mesh.face_areas[covered & ~mesh.degenerate].sum())


#: The largest float below 1: the relative coverage of any cover that leaves a coverable face out.
BELOW_ONE = float(np.nextafter(1.0, 0.0))


def relative(instance: Instance, covered_area: float, n_covered: int) -> float:
    """A(X) / A(U) for a cover of ``n_covered`` coverable faces and area ``covered_area``: exactly 1.0
    when every coverable face is covered and below 1 whenever one is not, however the areas round
    (a sliver face of a million-face mesh is less than float64's rounding of their sum)."""
    return relative_to(instance.coverable_area, instance.n_coverable, covered_area, n_covered)


def relative_to(total_area: float, n_total: int, covered_area: float, n_covered: int) -> float:
    """:func:`relative` of a cover of ``n_covered`` of ``n_total`` faces of area ``total_area``."""
    if n_covered >= n_total:
        return 1.0
    return min(covered_area / total_area, BELOW_ONE) if total_area > 0 else BELOW_ONE


def boundary_length(mesh: Mesh, covered: np.ndarray) -> float:
    """L(X): total length of bd(X)."""
    return float(mesh.edge_lengths[boundary_edges(mesh, covered)].sum())


def score(a, length, lam: float):
    """f_λ = A / L^λ (eq. 3); a closed, fully covered surface (L = 0) scores +inf for λ > 0."""
    a, length = np.asarray(a, dtype=np.float64), np.asarray(length, dtype=np.float64)
    if lam == 0:
        return a
    with np.errstate(divide="ignore"):
        return np.where(length > 0, a / np.power(np.maximum(length, 1e-300), lam), np.where(a > 0, np.inf, 0.0))


def union_boundary(mesh: Mesh, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """bd(X1 ∪ X2) from the parts' boundaries, Remark 1 (eq. 4) with one correction.

    Eq. 4 as printed keeps every edge of bd(X1) ∩ bd(X2); an edge whose covered sides are
    split between the parts (X1 holds one face on it, X2 the other) is interior to the union,
    so it is removed here. Without that term the rule overstates L on every such seam.
    """
    bd1, bd2 = boundary_edges(mesh, x1), boundary_edges(mesh, x2)
    ed1, ed2 = edge_covered_counts(mesh, x1) > 0, edge_covered_counts(mesh, x2) > 0
    union = (bd1 & ~ed2) | (bd2 & ~ed1) | (bd1 & bd2)  # eq. 4
    n = mesh.edge_face_count
    seam = (n > 1) & (edge_covered_counts(mesh, x1 | x2) >= n)
    return union & ~seam


@dataclass(eq=False)
class Instance:
    """Precomputed data of one planning problem: a mesh and the face sets of V candidates.

    Parameters
    ----------
    mesh : Mesh
    seen : (V, F) sparse bool
        Face sets of the candidate views (degenerate faces must be absent).
    """

    mesh: Mesh
    seen: sp.csr_matrix

    def __post_init__(self):
        m = sp.csr_matrix(self.seen, dtype=bool)
        m.eliminate_zeros()
        m.sort_indices()
        self.seen = m

    @property
    def n_views(self) -> int:
        return self.seen.shape[0]

    @cached_property
    def coverable(self) -> np.ndarray:
        """(F,) bool: faces seen by at least one candidate (the set U)."""
        return frozen(np.bincount(self.seen.indices, minlength=self.seen.shape[1]) > 0)

    @cached_property
    def length_tolerance(self) -> float:
        """Boundary lengths below this are 0: far above the residue of summing edge lengths
        in any order, far below any one edge of a sane mesh."""
        return LENGTH_RTOL * float(self.mesh.edge_lengths.sum())

    @cached_property
    def coverable_area(self) -> float:
        return area(self.mesh, self.coverable)

    @cached_property
    def n_coverable(self) -> int:
        """|U|: the faces some candidate sees (never a degenerate one)."""
        return int(self.coverable.sum())

    def coverable_views(self) -> sp.csr_matrix:
        """(F_U, V) bool CSR: the candidates that see each coverable face, faces in mesh order and
        candidates ascending (:attr:`face_views` without its empty rows)."""
        faces = np.flatnonzero(self.coverable)
        indptr, views = self.face_views
        rows = np.append(indptr[faces], indptr[-1])  # the faces left out see nothing: no gap between rows
        return sp.csr_matrix((np.ones(len(views), dtype=bool), views.astype(np.int32), rows),
                             shape=(len(faces), self.n_views))

    @cached_property
    def view_index_dtype(self) -> type:
        """The smallest integer type that holds a candidate index: the cover kernel streams
        lists of them, and uint16 halves that memory traffic (a third off an add)."""
        return np.uint16 if self.n_views <= np.iinfo(np.uint16).max else np.int32

    @cached_property
    def face_views(self) -> tuple[np.ndarray, np.ndarray]:
        """CSR (F + 1,), (nnz,) :attr:`view_index_dtype`: the candidates that see each face, ascending
        (written straight in the small index type: no (F, V) matrix of int32 is built on the way)."""
        m = self.seen
        views = np.empty(m.nnz, dtype=self.view_index_dtype)
        indptr = transpose(m.indptr, m.indices, m.shape[1], views)
        return frozen(indptr), frozen(views)

    @cached_property
    def face_view_counts(self) -> np.ndarray:
        """(F,) int64 candidates that see each face."""
        return frozen(np.diff(self.face_views[0]))

    @cached_property
    def edge_faces(self) -> tuple[np.ndarray, np.ndarray]:
        """CSR (E + 1,), (nnz,) int64: the non-degenerate faces of each edge, ascending."""
        mesh = self.mesh
        good = np.flatnonzero(~mesh.degenerate)
        edges = mesh.face_edges[good].ravel()
        faces = np.repeat(good, 3)
        order = np.argsort(edges, kind="stable")  # faces ascending within each edge
        indptr = np.zeros(len(mesh.edges) + 1, dtype=np.int64)
        np.cumsum(np.bincount(edges, minlength=len(mesh.edges)), out=indptr[1:])
        return frozen(indptr), frozen(faces[order].astype(np.int64))

    @cached_property
    def view_sizes(self) -> np.ndarray:
        """(V,) int64 faces each candidate sees."""
        return frozen(np.diff(self.seen.indptr).astype(np.int64))

    @cached_property
    def view_areas(self) -> np.ndarray:
        """(V,) float64 area each candidate sees."""
        return frozen(row_sums(self.seen.indptr, self.seen.indices, self.mesh.face_areas))

    @cached_property
    def edge_candidates(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The cover kernel's view of the (V, E) incidence of candidates and edges: per edge, the
        candidates that see only some of its faces (ascending), then those that see all of them
        (ascending), with their masks; ``split`` (E,) is where the second group starts. Edges with
        more faces than a mask holds keep one ascending group (``split`` at its end).

        A mask has bit i set when the candidate sees the edge's i-th face (:attr:`edge_faces`). Built
        by merging the faces' view lists (:attr:`face_views`), in the final arrays only.

        Returns (E + 1,) int64 pointers, (nnz,) candidates (:attr:`view_index_dtype`), (nnz,) uint8
        masks, (E,) int64 split positions."""
        return self._edges[0]

    @property
    def has_boundary(self) -> bool:
        """Whether NBV's boundary structures (:attr:`edge_candidates`) are built already."""
        return "_edges" in vars(self)

    @cached_property
    def _edges(self):
        ef_indptr, ef_faces = self.edge_faces
        fv_indptr, fv_views = self.face_views
        partial, full = edge_candidate_counts(ef_indptr, ef_faces, fv_indptr, fv_views)
        indptr = np.zeros(len(partial) + 1, dtype=np.int64)
        np.cumsum(partial + full, out=indptr[1:])
        split = indptr[:-1] + partial
        rows = np.empty(indptr[-1], dtype=self.view_index_dtype)
        masks = np.empty(indptr[-1], dtype=np.uint8)
        delta_length = np.zeros(self.n_views)
        edge_candidate_lists(ef_indptr, ef_faces, fv_indptr, fv_views, self.mesh.edge_lengths, indptr, split,
                             rows, masks, delta_length)
        return (frozen(indptr), frozen(rows), frozen(masks), frozen(split)), frozen(delta_length)

    @cached_property
    def initial(self) -> dict:
        """Per-candidate arrays of the empty cover state, computed once and copied per reset."""
        return {"delta_length": self._edges[1], "gain": self.view_areas}

    def state(self, boundary: bool = True) -> CoverState:
        """A fresh, empty cover state; ``boundary=False`` keeps area gains only (λ = 0 scores),
        so none of the per-edge structures is built: a fraction of the memory and set-up."""
        return CoverState(self, boundary)


@dataclass(frozen=True, eq=False)
class Snapshot:
    """What :meth:`CoverState.snapshot` keeps: (ceil(F / 8),) uint8 covered bits, A, L, the
    chosen views, the number of covered faces, and the (V,) overlap, gain and boundary-change arrays."""

    covered_bits: np.ndarray
    area: float
    length: float
    chosen: tuple
    n_covered: int
    overlap: np.ndarray
    gain: np.ndarray
    delta_length: np.ndarray

    @property
    def nbytes(self) -> int:
        return self.covered_bits.nbytes + self.overlap.nbytes + self.gain.nbytes + self.delta_length.nbytes


class CoverState:
    """The covered set X and, for every candidate v, the area gain and boundary change of X ∪ F_v.

    Adding a view touches only the faces it newly covers, their edges, and the candidates
    that see those edges, so a step costs in proportion to what changed, not to V x F.
    """

    def __init__(self, instance: Instance, boundary: bool = True):
        self.instance = instance
        mesh = instance.mesh
        self.covered = np.zeros(mesh.n_faces, dtype=bool)
        self.area = 0.0
        self.length = 0.0
        self.n_covered = 0
        self.chosen: list[int] = []
        self.overlap = np.zeros(instance.n_views, dtype=np.int64)
        self.boundary = boundary
        if boundary:
            start = instance.initial
            self.gain = start["gain"].copy()
            self.delta_length = start["delta_length"].copy()
            self._edge_mark = np.zeros(len(mesh.edges), dtype=np.int8)
        else:
            self.gain = instance.view_areas.copy()
            self.delta_length = np.zeros(instance.n_views)
            self._edge_mark = None

    def copy(self) -> CoverState:
        """An independent copy."""
        out = object.__new__(CoverState)
        out.instance, out.area, out.length, out.chosen = self.instance, self.area, self.length, list(self.chosen)
        out.n_covered, out.boundary = self.n_covered, self.boundary
        for name in self._ARRAYS:
            setattr(out, name, getattr(self, name).copy())
        out._edge_mark = self._edge_mark  # all-zero scratch between calls
        return out

    _ARRAYS = ("covered", "overlap", "gain", "delta_length")

    def snapshot(self) -> Snapshot:
        """A compact copy to come back to with :meth:`load`: the covered set as bits and the
        per-candidate arrays, F / 8 + 24 V bytes (nothing per edge is stored: the kernel reads
        an edge's covered count off its faces)."""
        return Snapshot(np.packbits(self.covered), self.area, self.length, tuple(self.chosen), self.n_covered,
                        self.overlap.copy(), self.gain.copy(), self.delta_length.copy())

    def load(self, snap: Snapshot) -> None:
        """Become the cover state ``snap`` was taken of (of this instance), in place: restoring on a
        cache miss allocates no arrays and no scratch."""
        self.area, self.length, self.chosen, self.n_covered = snap.area, snap.length, list(snap.chosen), snap.n_covered
        self.covered[:] = np.unpackbits(snap.covered_bits, count=len(self.covered)).view(bool)
        self.overlap[:], self.gain[:], self.delta_length[:] = snap.overlap, snap.gain, snap.delta_length

    @property
    def fresh(self) -> np.ndarray:
        """(V,) int64 faces each candidate would newly cover."""
        return self.instance.view_sizes - self.overlap

    @property
    def coverage(self) -> float:
        """A(X) / A(U): the relative coverage used by the RCC (:func:`relative`)."""
        return relative(self.instance, self.area, self.n_covered)

    def eligible(self) -> tuple[np.ndarray, bool]:
        """Candidates NBV may take (Alg. 1): they add area and overlap X (any, while X is empty).

        Returns the (V,) bool mask and whether it fell back to non-overlapping candidates,
        which happens when the coverable surface has parts no overlapping view reaches.
        """
        adds = self.fresh > 0
        if not self.chosen:
            return adds, False
        ok = adds & (self.overlap > 0)
        if ok.any() or not adds.any():
            return ok, False
        return adds, True

    def union_scores(self, lam: float) -> np.ndarray:
        """(V,) f_λ(X ∪ F_v) for every candidate; a union boundary shorter than
        :attr:`Instance.length_tolerance` (rounding residue of the incremental sums) is 0."""
        if lam == 0:
            return self.area + self.gain
        if not self.boundary:
            raise ValueError("this cover state keeps no boundary (Instance.state(boundary=False)): λ must be 0")
        lengths = self.length + self.delta_length
        return score(self.area + self.gain, np.where(lengths < self.instance.length_tolerance, 0.0, lengths), lam)

    def add(self, view: int) -> np.ndarray:
        """Cover the faces of ``view``; returns the (k,) newly covered face indices."""
        inst, mesh = self.instance, self.instance.mesh
        m = inst.seen
        faces = m.indices[m.indptr[view]:m.indptr[view + 1]]
        new = faces[~self.covered[faces]]
        self.chosen.append(int(view))
        if len(new) == 0:
            return new
        self.n_covered += len(new)
        self.area += float(mesh.face_areas[new].sum())
        fv_indptr, fv_views = inst.face_views
        if not self.boundary:
            cover_area(new, mesh.face_areas, self.covered.view(np.uint8), fv_indptr, fv_views, self.gain, self.overlap)
            self.gain[self.fresh == 0] = 0.0
            return new
        ef_indptr, ef_faces = inst.edge_faces
        ve_indptr, rows, masks, split = inst.edge_candidates
        self.length += cover_faces(new, mesh.face_areas, mesh.face_edges, mesh.edge_lengths, mesh.edge_face_count,
                                   self.covered.view(np.uint8), ef_indptr, ef_faces,
                                   fv_indptr, fv_views, ve_indptr, rows, masks, split,
                                   self.gain, self.overlap, self.delta_length, self._edge_mark)
        self.gain[self.fresh == 0] = 0.0  # no round-off residue on views with nothing new
        return new
