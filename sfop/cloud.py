"""Steps 0-1 for a point cloud: normals, local triangles, the point-cloud Laplacian.

A point cloud (points, optionally normals; no faces) is matched like a mesh.
Its Laplacian follows Sharp & Crane 2020: around each point, the Delaunay
triangles of its nearest neighbours in its tangent plane that touch it
(:func:`local_triangles`); the Laplacian of their union is the intrinsic Delaunay
Laplacian of its tufted cover (``robust-laplacian``, a dependency of sfop), over 3,
area-normalised like a mesh's. Unlike their package, a neighbour counts only where it
lies on the point's own sheet of surface: its normal faces the same way and it is
near the tangent plane (:data:`sfop.constants.CLOUD_SHEET_FACING`,
:data:`~sfop.constants.CLOUD_SHEET_ELEVATION`). Where two parts of a body touch
(a hand on a thigh, the thighs) their points are nearer than a ring of neighbours;
without the test the Laplacian joins them, as topological noise would, and the
matching fails (FAUST_remeshed clouds: docs/meshes.md). The steps that need
triangles -- the orientation term of the initial map, the orientation field of the
flip correction, the stretch -- run on a *tangent fan soup*: around each point, its
nearest neighbours sorted by angle in the tangent plane, joined into the triangles of
a fan (:func:`tangent_fans`). The soup overlaps itself (each patch of surface is
covered about three times), which the orientation terms do not mind: they are
normalised, and only their sign pattern matters. Its windings follow the normals, so
normals decide orientation: from the file where it has them, else estimated by
:func:`estimate_normals` and oriented consistently (Hoppe et al. 1992).
"""

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components, minimum_spanning_tree
from scipy.spatial import cKDTree

from .constants import (
    CLOUD_FAN,
    CLOUD_NEIGHBOURS,
    CLOUD_NORMALS,
    CLOUD_OUTLIER,
    CLOUD_SHEET_ELEVATION,
    CLOUD_SHEET_FACING,
)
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
    neighbour graph ``idx`` (n, k), weighted by ``1 - |n_i . n_j|``, plus 2 where
    either point is off the other's tangent plane (elevation sine above
    :data:`CLOUD_SHEET_ELEVATION`): the tree steps along a sheet where it can, not
    across to a nearby part.

    Each connected part then faces outwards as a whole: its sign makes the flux
    ``sum_i n_i . (x_i - c)`` positive (c its centroid; for a closed surface three times
    its volume, by the divergence theorem), which no single point can tip.
    """
    n = len(V)
    rows = np.repeat(np.arange(n), idx.shape[1])
    cols = idx.reshape(-1)
    D = V[cols] - V[rows]
    length = np.linalg.norm(D, axis=1)
    off = (
        np.maximum(np.abs(np.einsum("ij,ij->i", D, N[rows])), np.abs(np.einsum("ij,ij->i", D, N[cols])))
        > CLOUD_SHEET_ELEVATION * length
    )
    w = 1.0 - np.abs(np.einsum("ij,ij->i", N[rows], N[cols])) + 2.0 * off + 1e-6
    g = sp.coo_matrix((w, (rows, cols)), shape=(n, n)).tocsr()
    tree = minimum_spanning_tree(g.maximum(g.T))
    tree = (tree + tree.T).tocsr()
    n_parts, labels = connected_components(tree, directed=False)
    parent = np.arange(n)
    for c in range(n_parts):  # one breadth-first search per connected part
        members = np.flatnonzero(labels == c)
        _, pred = breadth_first_order(tree, members[0], directed=False, return_predecessors=True)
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
    count = np.bincount(labels, minlength=n_parts)[:, None]
    centre = np.stack([np.bincount(labels, V[:, j], n_parts) for j in range(3)], axis=1) / count
    flux = np.bincount(labels, np.einsum("ij,ij->i", N, V - centre[labels]), n_parts)
    return N * np.where(flux < 0, -1.0, 1.0)[labels][:, None]


def outlying_points(V, k=CLOUD_NORMALS):
    """(n,) True for the points of a cloud V (n, 3) off the surface the others sample.

    A point's height above the tangent plane of each of its k nearest neighbours
    (their least-variance directions), over that neighbour's spacing (mean distance to
    its own k nearest); a point whose median height is above :data:`CLOUD_OUTLIER` is
    outlying: a stray reflection, dust, a point of another object. Points on the
    surface stay below, but for a few at fingertips (they take a neighbour's map).
    Dimensionless: the same at any scale and sampling density.
    """
    V = np.asarray(V, dtype=np.float64)
    if len(V) <= k + 1:
        return np.zeros(len(V), dtype=bool)
    idx = neighbours(V, k)
    spacing = np.linalg.norm(V[idx] - V[:, None], axis=2).mean(axis=1)
    normal = _spread_normals(V, idx)
    h = np.abs(np.einsum("nkc,nkc->nk", V[:, None] - V[idx], normal[idx]))
    return np.median(h / np.maximum(spacing[idx], 1e-300), axis=1) > CLOUD_OUTLIER


def estimate_normals(V, k=CLOUD_NORMALS, idx=None):
    """Unit normals (n, 3) of a point cloud V (n, 3), consistently oriented.

    Each normal is the direction of least variance of the point and its k
    nearest neighbours; the signs are made to agree along a minimum spanning tree
    of the neighbour graph (Hoppe et al. 1992) that keeps to each sheet, and each
    connected part is turned to face outwards (:func:`_orient_along_tree`).
    ``idx``: a :func:`neighbours` table of at least k columns, if already known.
    """
    V = np.asarray(V, dtype=np.float64)
    idx = neighbours(V, k) if idx is None else idx[:, :k]
    return _orient_along_tree(_spread_normals(V, idx), V, idx)


def _spread_normals(V, idx):
    """Unit normals (n, 3), unoriented: each point's direction of least variance among
    itself and its neighbours ``idx`` (n, k)."""
    P = np.concatenate([V[:, None], V[idx]], axis=1)  # (n, k+1, 3)
    P = P - P.mean(axis=1, keepdims=True)
    return np.linalg.eigh(np.einsum("nki,nkj->nij", P, P))[1][:, :, 0]


def _tangent_frame(N):
    """Unit tangents e1, e2 (n, 3) with (e1, e2, N) right-handed: angles from e1 towards
    e2 turn counter-clockwise about N."""
    a = np.where(np.abs(N[:, [0]]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = np.cross(N, a)
    e1 /= np.linalg.norm(e1, axis=1, keepdims=True)
    return e1, np.cross(N, e1)


def _cyclic_neighbours(active):
    """For each column of the boolean (n, k) ``active``, the previous and the next active
    column of its row, cyclically (a row with none active gives 0)."""
    n, k = active.shape
    cols = np.arange(k)
    before = np.maximum.accumulate(np.where(active, cols, -1), axis=1)
    prev = np.concatenate([before[:, -1:], before[:, :-1]], axis=1)  # last active before j
    prev = np.where(prev < 0, before[:, -1:], prev)  # none before: wrap to the row's last
    after = np.minimum.accumulate(np.where(active, cols, k)[:, ::-1], axis=1)[:, ::-1]
    nxt = np.concatenate([after[:, 1:], after[:, :1]], axis=1)  # first active after j
    nxt = np.where(nxt >= k, after[:, :1], nxt)  # none after: wrap to the row's first
    return np.clip(prev, 0, k - 1), np.clip(nxt, 0, k - 1)


def same_sheet(V, N, idx):
    """(n, k) True where neighbour ``idx[i, j]`` lies on point i's own sheet of surface:
    its normal faces the same way (cosine above :data:`CLOUD_SHEET_FACING`) and it is
    near i's tangent plane (elevation sine below :data:`CLOUD_SHEET_ELEVATION`).

    A point whose neighbours all fail keeps them all (an outlier still gets triangles).
    """
    D = V[idx] - V[:, None]
    facing = np.einsum("nc,nkc->nk", N, N[idx]) > CLOUD_SHEET_FACING
    h = np.abs(np.einsum("nkc,nc->nk", D, N))
    near = h < CLOUD_SHEET_ELEVATION * np.linalg.norm(D, axis=2)
    ok = facing & near
    few = ok.sum(axis=1) < 3
    ok[few] = True
    return ok


def local_triangles(V, N, idx, keep=None):
    """The triangles (m, 3) around each point of its local Delaunay triangulation.

    V (n, 3) points, N (n, 3) unit normals, idx (n, k) each point's neighbours,
    keep (n, k) the neighbours to use (default all). Around point i, its neighbours are
    projected on its tangent plane; the Delaunay triangles of that planar set that have
    i as a corner are ``(i, r_j, r_j+1)`` over its Delaunay neighbours r in angular
    order, wound counter-clockwise about N (a pair more than half a turn apart, the
    edge of the cloud, gives none). Neighbour j is a Delaunay neighbour of i when
    its bisector bounds i's Voronoi cell: after the inversion ``q -> 2 q / |q|^2`` of
    the projected neighbours, when it is a corner of the convex hull of the inverted
    points and i. The hull is found for every point at once, removing in rounds each
    neighbour that lies inside the triangle of i and its two angular neighbours.
    """
    n, k = idx.shape
    D = V[idx] - V[:, None]
    e1, e2 = _tangent_frame(N)
    q = np.stack([np.einsum("nkc,nc->nk", D, e1), np.einsum("nkc,nc->nk", D, e2)], axis=2)
    r2 = (q**2).sum(axis=2)
    active = r2 > 1e-24 * max(r2.max(), 1e-300)
    if keep is not None:
        active &= keep
    p = 2 * q / np.maximum(r2, 1e-300)[..., None]
    theta = np.arctan2(q[..., 1], q[..., 0])
    order = np.argsort(np.where(active, theta, 10.0), axis=1, kind="stable")
    p = np.take_along_axis(p, order[..., None], axis=1)
    theta = np.take_along_axis(theta, order, axis=1)
    ring = np.take_along_axis(idx, order, axis=1)
    active = np.take_along_axis(active, order, axis=1)
    rows = np.arange(n)[:, None]
    while True:
        prev, nxt = _cyclic_neighbours(active)
        a, b = p[rows, prev], p[rows, nxt]
        ab = b - a
        side = ab[..., 0] * (p[..., 1] - a[..., 1]) - ab[..., 1] * (p[..., 0] - a[..., 0])
        side0 = ab[..., 0] * (-a[..., 1]) - ab[..., 1] * (-a[..., 0])  # the point i itself
        span = (theta[rows, nxt] - theta[rows, prev]) % (2 * np.pi)
        inside = active & (np.sign(side) == np.sign(side0)) & (span < np.pi) & (active.sum(1) >= 3)[:, None]
        if not inside.any():
            break
        active &= ~inside
    _, nxt = _cyclic_neighbours(active)
    gap = (theta[rows, nxt] - theta) % (2 * np.pi)
    use = active & (gap > 0) & (gap < np.pi)
    centre = np.broadcast_to(np.arange(n)[:, None], ring.shape)
    return np.stack([centre, ring, ring[rows, nxt]], axis=2)[use].astype(np.int64)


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
    e1, e2 = _tangent_frame(N)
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


def cloud_laplacian(V, N, k=CLOUD_NEIGHBOURS, idx=None):
    """Stiffness W (n, n, PSD, csc) and lumped mass A (n,) of a point cloud V (n, 3) with
    unit normals N (n, 3): the tufted intrinsic Delaunay Laplacian (robust-laplacian) of
    the :func:`local_triangles` of each point's k nearest :func:`same_sheet` neighbours,
    over 3 (each triangle is one of up to three points' local triangles).
    ``idx``: a :func:`neighbours` table of at least k columns, if already known."""
    try:
        import robust_laplacian
    except ImportError:
        raise InputError(
            "point clouds need robust-laplacian, missing from this installation: pip install robust-laplacian"
        ) from None
    V = np.ascontiguousarray(V, dtype=np.float64)
    idx = neighbours(V, k) if idx is None else idx[:, :k]
    F = local_triangles(V, N, idx, same_sheet(V, N, idx))
    W, M = robust_laplacian.mesh_laplacian(V, np.ascontiguousarray(F))
    return sp.csc_matrix(W) / 3.0, np.asarray(M.diagonal(), dtype=np.float64) / 3.0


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
    idx = neighbours(P, max(CLOUD_NEIGHBOURS, CLOUD_NORMALS, CLOUD_FAN))  # one search for every use
    N = estimate_normals(P, idx=idx) if N is None else N / np.linalg.norm(N, axis=1, keepdims=True)
    W, A = cloud_laplacian(P, N, idx=idx)  # the weights are scale-free; the mass scales with area
    if not np.isfinite(W.data).all() or not np.isfinite(A).all() or (A <= 0).any():
        raise SpectrumError(
            f"{name}: the point-cloud Laplacian is not finite or has zero-mass points (repeated points?)"
        )
    total = A.sum()
    centre = (A[:, None] * P).sum(axis=0) / total
    s = 1.0 / np.sqrt(total)
    Vn, A = (P - centre) * s, A / total
    evals, evecs = eigenpairs(W, A, k, name)
    return Spectrum(
        vertices=Vn, faces=tangent_fans(Vn, N, idx=idx), evals=evals, evecs=evecs, mass=A, scale=s / s0
    )
