"""Step 2b: sparse correspondences, a second source of starts beside the descriptors.

Every descriptor start comes from one global spectral descriptor (WKS) through a small
functional map; where WKS does not compare between two shapes (different bodies,
anisotropic meshing), all of them land in the same wrong basins. The sparse starts come
from geometry that the meshing and the body's proportions change little:

1. :func:`extremities`: the tips of a shape (hands, feet, head, tail), the local
   maxima of the average geodesic distance (AGD) within :data:`EXTREMITY_RADIUS`
   whose AGD stands above their neighbourhood's by :data:`EXTREMITY_PROMINENCE` of it;
   distances are along the unit-area surface's edges, so both are per sqrt(area).
2. :func:`consistent_sets`: the assignments of one shape's tips to the other's that
   keep their pairwise geodesic distances best (relative distortion, so that a longer
   arm is not a different arm), every one of them within :data:`SPARSE_TIE` of the
   best: the left/right and other symmetric assignments of a body tie on distances and
   are kept as separate sets.

Each set is a :class:`sfop.landmarks.Landmarks` that :func:`sfop.starts.sparse` turns
into a start through the landmark path (the distances to the set join the descriptors
of the initial map); the contest's one ranking decides between them and the
descriptor starts. A shape with fewer than :data:`SPARSE_MIN` tips (a sphere has none)
gives no set.
"""

import dataclasses
import itertools

import numpy as np
from scipy.sparse.csgraph import dijkstra

from .constants import (
    EXTREMITY_MAX,
    EXTREMITY_PROMINENCE,
    EXTREMITY_RADIUS,
    EXTREMITY_SOURCES,
    SPARSE_FLOOR,
    SPARSE_MIN,
    SPARSE_SETS,
    SPARSE_TIE,
)
from .geometry import edge_graph, finite_distances
from .landmarks import Landmarks
from .sampling import farthest_point_sampling


@dataclasses.dataclass(frozen=True)
class Extremities:
    """The tips of one shape: ``vertices`` (m,) of its working mesh, most prominent
    first; ``agd`` (m,) their average geodesic distance; ``distances`` (m, m) the
    geodesic distances between them (unit-area surface)."""

    vertices: np.ndarray
    agd: np.ndarray
    distances: np.ndarray

    def __len__(self):
        return len(self.vertices)


@dataclasses.dataclass(frozen=True)
class SparseSet:
    """One consistent assignment of tips: ``landmarks`` (vertices of a and b) and its
    ``distortion``, the root mean square relative change of the pairwise geodesics."""

    landmarks: Landmarks
    distortion: float


def extremities(
    spectrum,
    radius=EXTREMITY_RADIUS,
    prominence=EXTREMITY_PROMINENCE,
    n_sources=EXTREMITY_SOURCES,
    max_points=EXTREMITY_MAX,
):
    """The tips of a :class:`sfop.spectrum.Spectrum`'s shape: an :class:`Extremities`.

    A tip is a vertex whose average geodesic distance to ``n_sources`` farthest-point
    samples is the largest within ``radius`` of it and exceeds the least there by at
    least ``prominence * radius`` (distances on the unit-area surface, sqrt(area)
    units); at most ``max_points``, the highest first. A shape without tips (a sphere,
    whose AGD is flat) gets none.
    """
    V, F = spectrum.vertices, spectrum.faces
    G = edge_graph(V, F)
    sources = farthest_point_sampling(V, min(n_sources, len(V)))
    agd = finite_distances(dijkstra(G, directed=False, indices=sources).T).mean(axis=1)
    # the vertices no edge neighbour of which is higher, then the test within the radius
    C = G.tocoo()
    top = np.full(len(V), -np.inf)
    np.maximum.at(top, C.row, agd[C.col])
    candidates = np.flatnonzero(agd >= top)
    candidates = candidates[np.argsort(-agd[candidates], kind="stable")]
    keep = []
    if len(candidates):
        ball = np.isfinite(dijkstra(G, directed=False, indices=candidates, limit=radius))
        for row, c in enumerate(candidates):
            inside = agd[ball[row]]
            if inside.max() <= agd[c] and agd[c] - inside.min() >= prominence * radius:
                keep.append(c)
            if len(keep) == max_points:
                break
    keep = np.asarray(keep, dtype=np.int64)
    D = np.zeros((0, 0))
    if len(keep):
        D = finite_distances(dijkstra(G, directed=False, indices=keep)[:, keep])
    return Extremities(keep, agd[keep], D)


def consistent_sets(ea, eb, tie=SPARSE_TIE, max_sets=SPARSE_SETS, min_points=SPARSE_MIN):
    """The assignments of :class:`Extremities` ``ea`` to ``eb`` that keep the pairwise
    geodesics best: a list of :class:`SparseSet`, least distortion first.

    Every injective assignment of min(len(ea), len(eb)) tips of one shape to those of
    the other is scored by the root mean square of (d_a - d_b) / (d_a + d_b) over its
    pairs of tips; those at most ``1 + tie`` times the best's distortion plus
    :data:`sfop.constants.SPARSE_FLOOR` are kept, at most ``max_sets``. None when either shape
    has fewer than ``min_points`` tips.
    """
    m = min(len(ea), len(eb))
    if m < min_points:
        return []
    iu = np.triu_indices(m, 1)
    perms = np.array(list(itertools.permutations(range(len(eb)), m)), dtype=np.int64)  # (P, m)
    B = eb.distances[perms[:, iu[0]], perms[:, iu[1]]]  # (P, pairs)
    found = []
    for sub in itertools.combinations(range(len(ea)), m):
        s = np.asarray(sub)
        A = ea.distances[s[iu[0]], s[iu[1]]][None, :]
        cost = np.sqrt((((A - B) / np.maximum(A + B, 1e-12)) ** 2).mean(axis=1))
        order = np.argsort(cost, kind="stable")[:max_sets]
        found += [(float(cost[p]), s, perms[p]) for p in order]
    found.sort(key=lambda f: f[0])
    if not found:
        return []
    best = found[0][0]
    limit = best * (1 + tie) + SPARSE_FLOOR
    return [
        SparseSet(Landmarks(ea.vertices[s], eb.vertices[p]), round(c, 6))
        for c, s, p in found[:max_sets]
        if c <= limit
    ]
