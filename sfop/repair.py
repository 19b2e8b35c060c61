"""Step 0b: repair a mesh for the spectrum, and map results back to input vertices.

Real meshes carry defects that break a Laplacian but not the shape: vertices
stored twice at the same position (seams of STL-like exports, collapsed edges),
faces listed twice, faces that name a vertex twice, vertices that no face uses.
:func:`repair_mesh` builds a clean working mesh (welded, de-duplicated, without
unreferenced vertices) and a :class:`Repair` record that maps every *input*
vertex to a working vertex and back, so maps are always reported per input
vertex, in input order: the input mesh itself is never changed.
"""

import dataclasses
import logging

import numpy as np

from .constants import COMPONENT_KEEP
from .errors import MeshError
from .geometry import component_labels, edge_table, face_areas, pair_components, prescale

log = logging.getLogger("sfop")


@dataclasses.dataclass
class Repair:
    """How a working (repaired) mesh relates to the input mesh.

    nearest : (n_input,) int64, the working vertex of each input vertex: itself
        after welding, or for a vertex no face uses, the working vertex nearest
        to it in space.
    original : (n_work,) int64, the input vertex that stands for each working
        vertex (the first of a welded group).
    notes : list of str, what was repaired (empty when nothing was).
    """

    nearest: np.ndarray
    original: np.ndarray
    notes: list

    @property
    def n_input(self):
        return len(self.nearest)

    @property
    def changed(self):
        return bool(self.notes)

    def pull_map(self, p2p_work, target):
        """Map between input meshes from a map between working meshes.

        p2p_work : (n_work_a,) working vertices of b, one per working vertex of
            a (``self`` is a's record). target : b's :class:`Repair`.
        Returns (n_input_a,) input vertices of b, one per input vertex of a.
        """
        return target.original[np.asarray(p2p_work)[self.nearest]]


def repeats_vertex(F):
    """(m,) bool: faces that name one vertex twice."""
    return (F[:, 0] == F[:, 1]) | (F[:, 1] == F[:, 2]) | (F[:, 0] == F[:, 2])


def identity_repair(n):
    """The record of a mesh that needed no repair."""
    idx = np.arange(n, dtype=np.int64)
    return Repair(nearest=idx, original=idx.copy(), notes=[])


def weld_classes(V, F):
    """Representative (lowest index) of each vertex's weld class, (n,) int64.

    Two vertices at exactly the same position are welded only when that repairs
    the mesh: they share an edge (a collapsed edge or face), or both lie on a
    boundary (a seam, as in exports that split vertices along UV or normal
    discontinuities). Coincident vertices in the interior of the surface are
    distinct points that touch (a hand resting on a thigh) and stay apart.
    """
    n = len(V)
    _, pos, counts = np.unique(V, axis=0, return_inverse=True, return_counts=True)
    pos = pos.ravel()
    if (counts == 1).all():
        return np.arange(n, dtype=np.int64)
    e, _, ecount = edge_table(F)
    links = [e[pos[e[:, 0]] == pos[e[:, 1]]]]  # collapsed edges
    boundary = np.zeros(n, dtype=bool)
    boundary[e[ecount == 1].ravel()] = True
    shared = boundary & (counts[pos] > 1)
    if shared.any():  # seams: boundary copies of one point
        idx = np.flatnonzero(shared)
        order = idx[np.argsort(pos[idx], kind="stable")]
        same = pos[order[1:]] == pos[order[:-1]]
        links.append(np.c_[order[:-1][same], order[1:][same]])
    links = np.concatenate(links)
    if len(links) == 0:
        return np.arange(n, dtype=np.int64)
    label = pair_components(n, links)
    first = np.full(label.max() + 1, n, dtype=np.int64)
    np.minimum.at(first, label, np.arange(n))
    return first[label]


def component_area_shares(V, F, labels):
    """(labels (m,) per face, shares (c,)): each face's connected component and each
    component's share of the total area (scale-free: on the prescaled mesh), from the
    vertex labels of :func:`sfop.geometry.component_labels`."""
    _, label = np.unique(labels[F[:, 0]], return_inverse=True)
    areas = np.bincount(label, weights=face_areas(prescale(V)[0], F))
    total = areas.sum()
    return label, areas / total if total > 0 else np.full(len(areas), 1.0 / len(areas))


def _main_components(V, F, n, notes, keep=COMPONENT_KEEP):
    """``(F', c)``: F without the faces of components smaller than ``keep`` times the
    largest one's area, and the number of components F' has."""
    label, share = component_area_shares(V, F, component_labels(F, n))
    big = share >= keep * share.max()
    if big.all():
        return F, len(share)
    lost = np.setdiff1d(F[~big[label]].ravel(), F[big[label]].ravel())
    notes.append(
        f"matched on {int(big.sum())} of {len(share)} connected components ({100 * share[big].sum():.2f}% "
        f"of the area); the {len(lost)} vertices of the others take the map of their nearest matched vertex"
    )
    return F[big[label]], int(big.sum())


def repair_mesh(V, F, name="mesh", weld=True):
    """Working copy of (V, F) fit for a Laplacian, and its :class:`Repair` record.

    Repairs, each logged once: exactly coincident vertices welded where they
    share an edge or both lie on a boundary (``weld``, see :func:`weld_classes`),
    faces that repeat a vertex dropped, faces listed twice (either orientation)
    kept once, unreferenced vertices left out of the working mesh (they take the
    map of the nearest working vertex), and so are the vertices of connected
    components smaller than :data:`sfop.constants.COMPONENT_KEEP` times the largest
    one's area (crumbs of marching cubes or scans: each would add a zero eigenvalue
    and eigenfunctions that live on it). Geometric degeneracy (zero-area faces
    with distinct vertices) is left to the robust Laplacian.

    V : (n, 3) float array. F : (m, 3) int array, indices in range.
    Returns ``(V_work, F_work, repair)``; when nothing needs repair, ``V_work``
    and ``F_work`` are the inputs and ``repair.changed`` is False.
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n = len(V)
    notes = []
    rep = np.arange(n, dtype=np.int64)  # input vertex -> representative input vertex
    if weld and n:
        rep = weld_classes(V, F)
        n_welded = int((rep != np.arange(n)).sum())
        if n_welded:
            notes.append(f"welded {n_welded} duplicated vertices")
    Fw = rep[F]
    bad = repeats_vertex(Fw)
    if bad.any():
        Fw = Fw[~bad]
        notes.append(f"dropped {int(bad.sum())} faces that repeat a vertex")
    if len(Fw):
        _, keep = np.unique(np.sort(Fw, axis=1), axis=0, return_index=True)
        if len(keep) < len(Fw):
            notes.append(f"dropped {len(Fw) - len(keep)} duplicated faces")
            Fw = Fw[np.sort(keep)]
    if len(Fw) == 0:
        raise MeshError(f"{name}: no valid triangle left (every face repeats a vertex)")
    used = np.zeros(n, dtype=bool)
    used[Fw.ravel()] = True
    n_unused = int((~used[rep]).sum())
    if n_unused:
        notes.append(f"{n_unused} unreferenced vertices take the map of their nearest neighbour")
    m_before = len(Fw)
    Fw, n_comp = _main_components(V, Fw, n, notes)
    if len(Fw) < m_before:  # the vertices of the components left out are no longer used
        used = np.zeros(n, dtype=bool)
        used[Fw.ravel()] = True
    if n_comp > 1:
        log.warning("%s: mesh has %d connected components; matching them together", name, n_comp)
    if not notes:
        return V, F, identity_repair(n)
    original = np.flatnonzero(used)  # working vertex -> input vertex
    work = np.full(n, -1, dtype=np.int64)
    work[original] = np.arange(len(original))
    nearest = work[rep]
    lost = nearest < 0
    if lost.any():
        from scipy.spatial import cKDTree

        nearest[lost] = cKDTree(V[original]).query(V[lost])[1]
    for note in notes:
        log.warning("%s: %s", name, note)
    return V[original], work[Fw], Repair(nearest=nearest, original=original, notes=notes)
