"""Landmarks: a few known correspondences, for pairs intrinsic geometry cannot decide.

A pair's landmarks are :class:`Landmarks` (vertex ``a[l]`` of the source matches
vertex ``b[l]`` of the target). They enter every step of a match:

- the initial map: each vertex's distances along the surface to the landmarks
  (:func:`landmark_distances`) join the WKS descriptors of the energy, weighted so that
  a few count as much as all the WKS (:data:`sfop.constants.LANDMARK_WEIGHT`);
- the contest: a hypothesis that sends more landmarks away from their partners
  (:func:`landmark_misses`) loses, whatever its scores;
- the refinement: every point-map step keeps the landmarks' rows (:func:`pin`) and
  searches with the distances appended to the spectral embedding
  (:data:`sfop.constants.LANDMARK_SEARCH`); the map returned sends each landmark onto
  its partner.

Files: ``sfop match --landmarks FILE`` reads ``i j`` pairs (:func:`read_landmarks`);
``sfop batch --landmarks-dir DIR`` one vertex a line per shape, row l of every file
the same landmark (:func:`read_landmark_list`), as the ``.vts`` ground-truth files are.
"""

import dataclasses
import os

import numpy as np
from scipy.sparse.csgraph import dijkstra

from .constants import LANDMARK_WEIGHT
from .errors import InputError
from .geometry import edge_graph, finite_distances
from .io import read_index_table
from .pointmap import pointmap_from_fmap


@dataclasses.dataclass(frozen=True)
class Landmarks:
    """Corresponding vertices of a pair: ``a`` (L,) of the source, ``b`` (L,) of the target.

    ``da`` (n_a, L), ``db`` (n_b, L): optionally, the :func:`landmark_distances` of
    every vertex of either shape (working meshes), measured once for a whole match
    (:meth:`on_working`); :meth:`distances` measures them when they are absent.
    """

    a: np.ndarray
    b: np.ndarray
    da: np.ndarray = None
    db: np.ndarray = None

    def __len__(self):
        return len(self.a)

    def swapped(self):
        """The landmarks of the pair matched the other way (target -> source)."""
        return Landmarks(self.b, self.a, self.db, self.da)

    def on_working(self, shape_a, shape_b):
        """The landmarks on the working (repaired) meshes of two :class:`sfop.Shape`,
        with their distances measured there."""
        a, b = shape_a.repair.nearest[self.a], shape_b.repair.nearest[self.b]
        da, db = landmark_distances(shape_a.spectrum, a), landmark_distances(shape_b.spectrum, b)
        return Landmarks(a, b, da, db)

    def distances(self, spec_a, spec_b):
        """``(da, db)``: the landmark distances on the two spectra's shapes."""
        da = landmark_distances(spec_a, self.a) if self.da is None else self.da
        db = landmark_distances(spec_b, self.b) if self.db is None else self.db
        return da, db


def check_landmarks(landmarks, n_a, n_b, where="landmarks", lines=None):
    """``landmarks`` as :class:`Landmarks` of a pair of n_a and n_b vertices (None stays None).

    Accepts :class:`Landmarks`, a pair ``(idx_a, idx_b)`` of equal-length integer
    sequences, or an (L, 2) array. Refused (``InputError`` naming ``where`` and, with
    ``lines`` (L,) file line numbers, the line): none at all, lengths that differ,
    non-integers, an index out of range, a vertex of either shape given twice.
    """
    if landmarks is None:
        return None
    if isinstance(landmarks, Landmarks):
        ia, ib = landmarks.a, landmarks.b
    else:
        arr = landmarks if isinstance(landmarks, np.ndarray) else None
        if arr is not None and arr.ndim == 2 and arr.shape[1] == 2:
            ia, ib = arr[:, 0], arr[:, 1]
        else:
            try:
                ia, ib = landmarks
            except (TypeError, ValueError):
                raise InputError(
                    f"{where}: expected a pair (source vertices, target vertices) or an (L, 2) array"
                ) from None
    ia, ib = np.asarray(ia), np.asarray(ib)
    if ia.ndim != 1 or ib.ndim != 1 or len(ia) != len(ib):
        raise InputError(
            f"{where}: source and target vertex lists must be 1-D and of one length, got shapes "
            f"{ia.shape} and {ib.shape}"
        )
    if not len(ia):
        raise InputError(f"{where}: no landmarks (give at least one pair of vertices)")
    for idx in (ia, ib):
        if not (
            np.issubdtype(idx.dtype, np.integer)
            or (np.issubdtype(idx.dtype, np.floating) and (idx % 1 == 0).all())
        ):
            raise InputError(f"{where}: landmark vertices must be integers, got {idx.dtype}")
    ia, ib = ia.astype(np.int64), ib.astype(np.int64)

    def also(row):
        return f"line {lines[row]}" if lines is not None else f"landmark {row}"

    def at(row):
        return f"{where}, {also(row)}"

    for idx, n, side in ((ia, n_a, "source"), (ib, n_b, "target")):
        bad = np.flatnonzero((idx < 0) | (idx >= n))
        if len(bad):
            r = int(bad[0])
            raise InputError(
                f"{at(r)}: {side} vertex {idx[r]} out of range for a {side} of {n} vertices (0..{n - 1})"
            )
        _, first, counts = np.unique(idx, return_index=True, return_counts=True)
        if (counts > 1).any():
            v = int(np.unique(idx)[np.flatnonzero(counts > 1)[0]])
            rows = np.flatnonzero(idx == v)
            raise InputError(
                f"{at(int(rows[1]))}: {side} vertex {v} is a landmark twice (also {also(int(rows[0]))})"
            )
    return Landmarks(ia, ib)


def read_landmarks(path, n_a=None, n_b=None, one_based=False):
    """The :class:`Landmarks` of a file of ``i j`` lines (source, target vertex; ``#``
    comments; 0-based unless ``one_based``), checked against n_a and n_b vertices."""
    path = os.fspath(path)
    table, lines = read_index_table(path, "landmark file", max_columns=2)
    if table.shape[1] != 2:
        raise InputError(
            f"{path}, line {lines[0]}: expected 'i j' (a source and a target vertex), got one column"
        )
    table = table - (1 if one_based else 0)
    big = np.iinfo(np.int64).max
    return check_landmarks(
        (table[:, 0], table[:, 1]), big if n_a is None else n_a, big if n_b is None else n_b, path, lines
    )


@dataclasses.dataclass(frozen=True)
class LandmarkList:
    """One shape's landmark file of a landmark folder: ``vertices`` (L,), ``lines`` (L,)
    their line numbers in ``path``."""

    path: str
    vertices: np.ndarray
    lines: np.ndarray


def read_landmark_list(path, one_based=False):
    """One shape's landmarks: a :class:`LandmarkList` of a file of one vertex a line
    (``#`` comments), row l of every shape's file the same landmark."""
    path = os.fspath(path)
    table, lines = read_index_table(path, "landmark file", max_columns=1)
    idx = table[:, 0] - (1 if one_based else 0)
    neg = np.flatnonzero(idx < 0)
    if len(neg):
        raise InputError(f"{path}, line {lines[neg[0]]}: vertex {idx[neg[0]]} is negative")
    return LandmarkList(path, idx, lines)


def read_landmark_dir(folder, stems, one_based=False):
    """The :class:`LandmarkList` of each shape stem that has a ``STEM.txt`` in ``folder``:
    {stem: LandmarkList}. Every file must hold as many landmarks as the others."""
    folder = os.fspath(folder)
    if not os.path.isdir(folder):
        raise InputError(f"{folder}: no landmark folder")
    out, first = {}, None
    for stem in dict.fromkeys(stems):
        path = os.path.join(folder, stem + ".txt")
        if not os.path.exists(path):
            continue
        lst = read_landmark_list(path, one_based)
        if first is None:
            first = lst
        elif len(lst.vertices) != len(first.vertices):
            raise InputError(
                f"{path}: {len(lst.vertices)} landmarks, but {first.path} has {len(first.vertices)} "
                "(row l of every file is the same landmark)"
            )
        out[stem] = lst
    return out


def pair_landmarks(la, lb, n_a, n_b):
    """The checked :class:`Landmarks` of a pair from its two shapes' :class:`LandmarkList`."""
    for lst, n in ((la, n_a), (lb, n_b)):
        bad = np.flatnonzero(lst.vertices >= n)
        if len(bad):
            r = int(bad[0])
            raise InputError(
                f"{lst.path}, line {lst.lines[r]}: vertex {lst.vertices[r]} out of range for a mesh "
                f"of {n} vertices (0..{n - 1})"
            )
        check_landmarks((lst.vertices, lst.vertices), n, n, lst.path, lst.lines)
    return Landmarks(la.vertices, lb.vertices)


def landmark_distances(spectrum, idx):
    """Distances along the surface from every vertex to the vertices ``idx``, each
    column scaled to unit A-norm like the WKS: (n, len(idx)) float64.

    Shortest paths over the edges of the spectrum's faces (a point cloud's tangent
    fans), on the unit-area copy, so the columns of two shapes compare. Unlike a heat
    kernel, which fades a few eigenfunctions' wavelengths away, a distance tells apart
    every pair of far points, such as a left and a right hand seen from the head, and
    it changes little when a body part is longer or thicker than its partner's. A
    vertex that no path reaches takes the column's largest distance.
    """
    graph = edge_graph(spectrum.vertices, spectrum.faces)
    D = finite_distances(dijkstra(graph, directed=False, indices=np.asarray(idx, dtype=np.int64)).T)
    return D / np.sqrt(spectrum.mass @ D**2)[None, :]


def landmark_scale(n_wks, n_landmark, weight=LANDMARK_WEIGHT):
    """The factor on each landmark descriptor so that they weigh ``weight`` times the
    ``n_wks`` WKS descriptors together in the energy (each term is quadratic in its
    descriptor)."""
    return float(np.sqrt(weight * n_wks / n_landmark))


def landmark_misses(spec_a, spec_b, C, landmarks, apart, nn_method="auto"):
    """How many landmarks the functional map ``C`` (coefficients on b -> on a, as
    :func:`sfop.pointmap.pointmap_from_fmap` reads it) sends more than ``apart``
    (sqrt-area units) from their partners; 0 without landmarks. Read from C, not from
    a point map: a refinement keeps the landmarks' own rows (:func:`pin`), so only its
    functional map says whether it agrees with them."""
    if landmarks is None:
        return 0
    ka, kb = C.shape
    near = pointmap_from_fmap(C, spec_a.evecs[landmarks.a, :ka], spec_b.evecs[:, :kb], method=nn_method)
    V = spec_b.vertices
    return int((np.linalg.norm(V[near] - V[landmarks.b], axis=1) > apart).sum())


def pin(p2p, landmarks):
    """``p2p`` (n_a,) with each landmark of a sent onto its partner (a copy)."""
    if landmarks is None:
        return p2p
    out = np.array(p2p, dtype=np.int64)
    out[landmarks.a] = landmarks.b
    return out
