"""Steps 0-1 for a point cloud: normals, a local triangle soup, the point-cloud Laplacian.

A point cloud (points, optionally normals; no faces) is matched like a mesh:
its spectrum comes from the point-cloud Laplacian of Sharp & Crane 2020
(``robust-laplacian``, a dependency of sfop: the intrinsic Delaunay
Laplacian of a tufted cover of local triangulations), area-normalised like a
mesh's. The steps that need triangles -- the orientation term of the initial
map, the orientation field of the flip correction, the stretch -- run on a
*tangent fan soup*: around each point, its nearest neighbours sorted by angle in
the tangent plane, joined into the triangles of a fan (:func:`tangent_fans`).
The soup overlaps itself (each patch of surface is covered about three times),
which the orientation terms do not mind: they are normalised, and only their
sign pattern matters. Its windings follow the normals, so normals decide
orientation: from the file where it has them, else estimated by
:func:`estimate_normals` and oriented consistently (Hoppe et al. 1992).
"""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree
from scipy.spatial import cKDTree

from .constants import CLOUD_FAN, CLOUD_NORMALS
from .errors import InputError, MeshError, SpectrumError
from .geometry import face_areas, prescale
from .spectrum import Spectrum, eigenpairs


def neighbours(V, k):
    """(n, k) indices of each point's k nearest other points, nearest first."""
    k = min(int(k), len(V) - 1)
    _, idx = cKDTree(V).query(V, k + 1)
    return idx[:, 1:]


def _orient_along_tree(N, V, idx):
    """N (n, 3) with signs made to agree along a minimum spanning tree of the
    neighbour graph ``idx`` (n, k), weighted by ``1 - |n_i . n_j|``.

    Each connected part is rooted at its point of largest x, whose normal is made
    to point to +x (outwards, at an extreme point).
    """
    n = len(V)
    rows = np.repeat(np.arange(n), idx.shape[1])
    cols = idx.reshape(-1)
    w = 1.0 - np.abs(np.einsum("ij,ij->i", N[rows], N[cols])) + 1e-6
    g = sp.coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    tree = minimum_spanning_tree(g.maximum(g.T))
    tree = (tree + tree.T).tocsr()
    n_parts, labels = connected_components(tree, directed=False)
    parent = np.arange(n)
    roots = []
    for c in range(n_parts):  # one breadth-first search per connected part
        members = np.flatnonzero(labels == c)
        root = members[np.argmax(V[members, 0])]
        roots.append(root)
        _, pred = breadth_first_order(tree, root, directed=False, return_predecessors=True)
        sel = pred[members] >= 0
        parent[members[sel]] = pred[members[sel]]
    # each point's sign relative to its parent, then the product up to the root by
    # pointer jumping: log(depth) vectorised steps, no loop over points
    value = np.sign(np.einsum("ij,ij->i", N, N[parent]))
    value[value == 0] = 1.0
    anc = parent.copy()
    while (anc != anc[anc]).any():
        value = value * value[anc]
        anc = anc[anc]
    N = N * value[:, None]
    roots = np.array(roots)
    flip = np.where(N[roots, 0] < 0, -1.0, 1.0)
    return N * flip[labels][:, None]


def estimate_normals(V, k=CLOUD_NORMALS, idx=None):
    """Unit normals (n, 3) of a point cloud V (n, 3), consistently oriented.

    Each normal is the direction of least variance of the point and its k
    nearest neighbours; the signs are made to agree along a minimum spanning tree
    of the neighbour graph (Hoppe et al. 1992), rooted at the point of largest x,
    whose normal points to +x. On a closed surface they then point outwards.
    ``idx``: a :func:`neighbours` table of at least k columns, if already known.
    """
    V = np.asarray(V, dtype=np.float64)
    idx = neighbours(V, k) if idx is None else idx[:, :k]
    P = np.concatenate([V[:, None], V[idx]], axis=1)  # (n, k+1, 3)
    P = P - P.mean(axis=1, keepdims=True)
    _, vecs = np.linalg.eigh(np.einsum("nki,nkj->nij", P, P))
    return _orient_along_tree(vecs[:, :, 0], V, idx)


def tangent_fans(V, N, k=CLOUD_FAN, idx=None):
    """A triangle soup (m, 3) over a point cloud: a fan around every point.

    The k nearest neighbours of each point, sorted by angle about its normal
    in the tangent plane, joined to the point in consecutive pairs; a pair more
    than half a turn apart (the edge of the cloud) and degenerate triangles are
    left out. Windings are counter-clockwise about the normals. ``idx``: a
    :func:`neighbours` table of at least k columns, if already known.
    """
    V = np.asarray(V, dtype=np.float64)
    idx = neighbours(V, k) if idx is None else idx[:, :k]
    D = V[idx] - V[:, None]  # (n, k, 3)
    a = np.where(np.abs(N[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(N, a)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    e2 = np.cross(N, e1)
    theta = np.arctan2(np.einsum("nkc,nc->nk", D, e2), np.einsum("nkc,nc->nk", D, e1))
    order = np.argsort(theta, axis=1)
    theta = np.take_along_axis(theta, order, axis=1)
    ring = np.take_along_axis(idx, order, axis=1)
    gap = (np.roll(theta, -1, axis=1) - theta) % (2 * np.pi)
    centre = np.broadcast_to(np.arange(len(V))[:, None], ring.shape)
    F = np.stack([centre, ring, np.roll(ring, -1, axis=1)], axis=2)[gap < np.pi]
    areas = face_areas(V, F)
    F = F[areas > 1e-12 * areas.max()]
    return F.astype(np.int64)


def validate_cloud(V, N=None, name="point cloud"):
    """Check a point cloud: V (n, 3) finite, at least 4 points not on one plane;
    N (n, 3) finite non-zero normals or None. Raises ``MeshError`` (one line)."""
    V = np.asarray(V)
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshError(f"{name}: points must be an (n, 3) array, got shape {V.shape}")
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        raise MeshError(
            f"{name}: non-finite coordinates at {bad.sum()} points (first: point {np.flatnonzero(bad)[0]})"
        )
    if len(V) < 4 or np.linalg.matrix_rank(V - V.mean(axis=0), tol=1e-9 * np.abs(V).max()) < 3:
        raise MeshError(f"{name}: a point cloud needs at least 4 points that are not on one plane")
    if N is not None:
        N = np.asarray(N)
        if N.shape != V.shape:
            raise MeshError(f"{name}: normals must be an (n, 3) array like the points, got {N.shape}")
        norm = np.linalg.norm(N, axis=1)
        bad = ~np.isfinite(norm) | (norm == 0)
        if bad.any():
            raise MeshError(
                f"{name}: zero or non-finite normal at {bad.sum()} points (first: point "
                f"{np.flatnonzero(bad)[0]})"
            )


def cloud_laplacian(V):
    """Stiffness W (n, n, PSD, csc) and lumped mass A (n,) of a point cloud (robust-laplacian)."""
    try:
        import robust_laplacian
    except ImportError:
        raise InputError(
            "point clouds need robust-laplacian, missing from this installation: pip install robust-laplacian"
        ) from None
    W, M = robust_laplacian.point_cloud_laplacian(np.ascontiguousarray(V, dtype=np.float64))
    return sp.csc_matrix(W), np.asarray(M.diagonal(), dtype=np.float64)


def cloud_spectrum(V, N=None, k=200, name="point cloud"):
    """The first k eigenpairs of a point cloud: a :class:`sfop.spectrum.Spectrum`.

    V (n, 3) points, N (n, 3) normals or None (then :func:`estimate_normals`).
    The cloud is centred and scaled to unit area (the point-cloud Laplacian's
    mass sums to 1, as a mesh's does); ``faces`` is its :func:`tangent_fans` soup.
    """
    n = len(V)
    if not isinstance(k, (int, np.integer)) or k < 2:
        raise InputError(f"k must be an integer >= 2, got {k!r}")
    if k >= n:
        raise InputError(
            f"{name}: point cloud too small for k={k}: it has {n} points (k must be below the point count)"
        )
    P, _, s0 = prescale(V)  # O(1) units first: no overflow at any input scale
    W, A = cloud_laplacian(P)  # the weights are scale-free; the mass scales with area
    if not np.isfinite(W.data).all() or not np.isfinite(A).all() or (A <= 0).any():
        raise SpectrumError(
            f"{name}: the point-cloud Laplacian is not finite or has zero-mass points (repeated points?)"
        )
    total = A.sum()
    centre = (A[:, None] * P).sum(axis=0) / total
    s = 1.0 / np.sqrt(total)
    Vn, A = (P - centre) * s, A / total
    idx = neighbours(Vn, max(CLOUD_NORMALS, CLOUD_FAN))  # one search for both uses
    N = estimate_normals(Vn, idx=idx) if N is None else N / np.linalg.norm(N, axis=1, keepdims=True)
    evals, evecs = eigenpairs(W, A, k, name)
    return Spectrum(
        vertices=Vn, faces=tangent_fans(Vn, N, idx=idx), evals=evals, evecs=evecs, mass=A, scale=s / s0
    )
