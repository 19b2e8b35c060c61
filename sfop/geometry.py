"""Geometry of triangle meshes, shared by every step: scale, triangles, edges, components.

Small functions over arrays: ``V`` (n, 3) float vertex positions, ``F`` (m, 3)
int triangles. Nothing here reorders or merges vertices.
"""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components


def prescale(V):
    """``(V', c, s)`` with V' = (V - c) / s, c the bounding-box centre and s a power of
    two near the largest coordinate: areas of V' neither overflow nor underflow
    whatever the units of V, and a mesh scaled by a power of two gives the same V'."""
    V = np.asarray(V, dtype=np.float64)
    if len(V) == 0:
        return V, np.zeros(3), 1.0
    c = 0.5 * (V.min(axis=0) + V.max(axis=0))
    r = float(np.abs(V - c).max())
    s = 2.0 ** np.round(np.log2(r)) if r > 0 and np.isfinite(r) else 1.0
    return (V - c) / s, c, s


def first_copies(V):
    """``(keep, index)`` for the distinct rows of V (n, 3), in order of first appearance:
    keep (d,) the row of each distinct position's first copy, index (n,) the distinct
    position of every row (``V[keep][index] == V``)."""
    _, first, inverse = np.unique(V, axis=0, return_index=True, return_inverse=True)
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    return first[order], rank[inverse.reshape(-1)]


def face_cross(V, F):
    """(m, 3) cross products (v1 - v0) x (v2 - v0): twice the area times the unit normal."""
    return np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])


def face_areas(V, F):
    """(m,) triangle areas."""
    return 0.5 * np.linalg.norm(face_cross(V, F), axis=1)


def face_normals_areas(V, F):
    """Unit face normals (m, 3) and face areas (m,)."""
    cross = face_cross(V, F)
    dbl = np.linalg.norm(cross, axis=1)
    return cross / dbl[:, None], 0.5 * dbl


def vertex_normals(V, F):
    """Area-weighted unit vertex normals (n, 3) of a triangle mesh (zero where undefined)."""
    n = face_cross(V, F)
    idx = F.T.ravel()  # each face's corners 0, then 1, then 2 (as adding them corner by corner)
    N = np.stack([np.bincount(idx, np.tile(n[:, c], 3), minlength=len(V)) for c in range(3)], axis=1)
    norm = np.linalg.norm(N, axis=1, keepdims=True)
    return N / np.where(norm > 0, norm, 1.0)


def unit_area(V, F):
    """``(V', s)``: V centred at its area-weighted centroid and scaled by s so its area is 1."""
    P, _, s0 = prescale(V)  # first to O(1) units: no overflow at any input scale
    tri = P[F]
    areas = 0.5 * np.linalg.norm(face_cross(P, F), axis=1)
    total = areas.sum()
    centre = (areas[:, None] * tri.mean(axis=1)).sum(axis=0) / total
    s = 1.0 / np.sqrt(total)
    return (P - centre) * s, s / s0


def gradient_operator(V, F):
    """Sparse (3m, n) per-face gradient: rows c*m + t hold component c on face t.

    The gradient of the hat function of corner i is (n x e_i) / (2 area), e_i the
    edge opposite the corner, counter-clockwise.
    """
    m, n = len(F), len(V)
    normals, areas = face_normals_areas(V, F)
    v = [V[F[:, i]] for i in range(3)]
    rows, cols, vals = [], [], []
    for corner in range(3):
        e = v[(corner + 2) % 3] - v[(corner + 1) % 3]
        g = np.cross(normals, e) / (2 * areas)[:, None]
        for c in range(3):
            rows.append(c * m + np.arange(m))
            cols.append(F[:, corner])
            vals.append(g[:, c])
    return sp.csr_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * m, n)
    )


def edge_table(F):
    """Undirected edges (e, 2) sorted per row, the edge id of each corner-edge
    (3m,: all (0,1) edges, then (1,2), then (2,0)), and each edge's face count."""
    und = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1).astype(np.int64)
    n = int(und.max(initial=-1)) + 1
    # one int64 key per edge sorts as the (i, j) rows do (an 80K mesh: 0.06 s, unique rows 0.5 s)
    keys, inv, counts = np.unique(und[:, 0] * n + und[:, 1], return_inverse=True, return_counts=True)
    edges = np.stack([keys // max(n, 1), keys % max(n, 1)], axis=1).reshape(-1, 2)
    return edges, inv.reshape(-1), counts


def pair_components(n, pairs):
    """Connected-component label (n,) of the graph on n nodes with edges ``pairs`` (p, 2)."""
    if len(pairs) == 0:
        return np.arange(n)
    g = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    return connected_components(g, directed=False)[1]


def component_labels(F, n):
    """(n,) connected-component label of each vertex of the vertex graph of faces ``F``."""
    i = F[:, [0, 1, 2]].ravel()
    j = F[:, [1, 2, 0]].ravel()
    adj = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    return connected_components(adj, directed=False)[1]


def icosphere(level):
    """Unit icosphere (V, F) with outward-oriented faces: 10 * 4**level + 2 vertices.

    A small exact test shape: its vertex set is symmetric under x -> -x.
    """
    t = (1 + 5**0.5) / 2
    V = np.array(
        [
            [-1, t, 0],
            [1, t, 0],
            [-1, -t, 0],
            [1, -t, 0],
            [0, -1, t],
            [0, 1, t],
            [0, -1, -t],
            [0, 1, -t],
            [t, 0, -1],
            [t, 0, 1],
            [-t, 0, -1],
            [-t, 0, 1],
        ],
        float,
    )
    F = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ]
    )
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    for _ in range(level):
        edges = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = V[uniq].mean(axis=1)
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = len(F)
        e01, e12, e20 = (len(V) + inv.reshape(-1)[i * m : (i + 1) * m] for i in range(3))
        V = np.vstack([V, mid])
        F = np.vstack(
            [
                np.c_[F[:, 0], e01, e20],
                np.c_[F[:, 1], e12, e01],
                np.c_[F[:, 2], e20, e12],
                np.c_[e01, e12, e20],
            ]
        )
    return V, F


def edge_graph(V, F):
    """(n, n) sparse matrix of the edge lengths of faces F (m, 3) over vertices V (n, 3),
    for shortest paths along the surface (a zero length is kept as 1e-12: no edge lost)."""
    n = len(V)
    i, j = edge_table(np.asarray(F))[0].T
    length = np.maximum(np.linalg.norm(V[i] - V[j], axis=1), 1e-12)
    return sp.coo_matrix((length, (i, j)), (n, n)).tocsr()


def finite_distances(D):
    """Shortest-path distances D (n, m) with the unreachable entries (other components)
    set to their column's largest distance."""
    far = ~np.isfinite(D)
    if far.any():
        top = np.where(far, 0.0, D).max(axis=0)
        D = np.where(far, top[None, :], D)
    return D
