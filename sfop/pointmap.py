"""Step 3: conversions between functional maps and point maps.

Convention: ``C`` (k_a, k_b) maps coefficients on the target b to coefficients on
the source a; a point map ``p2p`` (n_a,) gives for each vertex of a its vertex of b.
"""

import numpy as np
from scipy.spatial import cKDTree

KDTREE_MAX_DIM = 16
NN_METHODS = ("auto", "kdtree", "blas")  # the nearest-neighbour searches (see nearest_neighbors)
_BLOCK_ELEMENTS = 1 << 21  # entries of one distance block (8 MiB in float32): 5,000 x 5,000 at
#                           201 dimensions, one thread, 92 ms in one block against 78 ms in
#                           blocks of 419 rows (the same indices; 2,000 x 2,000: 13.3 -> 12.4 ms)


def nearest_neighbors(X, Y, method="auto"):
    """Index of the nearest row of ``Y`` for every row of ``X`` (Euclidean).

    Parameters
    ----------
    X : (n, d) queries. Y : (m, d) database.
    method : "auto" (KD-tree for d <= 16, blocked matrix products above),
        "kdtree" or "blas".

    Returns
    -------
    (n,) int64 array of row indices into ``Y``.
    """
    method = _search_method(np.shape(X)[1], method)
    if method == "kdtree":
        X = np.ascontiguousarray(X, dtype=np.float64)
        Y = np.ascontiguousarray(Y, dtype=np.float64)
        return cKDTree(Y).query(X, k=1, workers=-1)[1].astype(np.int64)
    if method != "blas":
        raise ValueError(f"unknown nearest-neighbour method {method!r}")
    return _nearest_augmented(_queries(X), _targets(Y))


def _search_method(d, method):
    """The search that ``method`` means in d dimensions ("auto": KD-tree up to
    :data:`KDTREE_MAX_DIM`, blocked matrix products above)."""
    if method == "auto":
        return "kdtree" if d <= KDTREE_MAX_DIM else "blas"
    return method


def _queries(X):
    """Rows ``[1, x]`` of X in single precision: the queries of the blas search.

    With the constant first, the queries of a size k are the first k + 1 columns
    of those of a larger size (a refinement keeps one array for all its sizes).
    """
    Xa = np.empty((len(X), np.shape(X)[1] + 1), dtype=np.float32)
    Xa[:, 0] = 1.0
    Xa[:, 1:] = X
    return Xa


def _targets(E, Ct=None):
    """Rows ``[|y|^2, -2y]`` in single precision of Y = E (or E @ Ct): their products
    with the queries are ``|x - y|^2 - |x|^2``, so one matrix product ranks the
    distances. Single precision halves the cost; distances are only compared.
    The product E @ (-2 Ct) is written in place (the scaling by -2 is exact).
    """
    k = np.shape(E)[1] if Ct is None else Ct.shape[1]
    Ya = np.empty((len(E), k + 1), dtype=np.float32)
    if Ct is None:
        np.multiply(E, -2.0, out=Ya[:, 1:], casting="same_kind")
    else:
        # in E's precision, as Y was (float32 eigenvectors: a float32 product)
        np.matmul(E, np.asarray(-2.0 * Ct, dtype=E.dtype), out=Ya[:, 1:], casting="same_kind")
    Ya[:, 0] = 0.25 * np.einsum("ij,ij->i", Ya[:, 1:], Ya[:, 1:])
    return Ya


def _nearest_augmented(Xa, Ya):
    """argmin over the rows of Ya for each row of Xa of ``Xa @ Ya.T``, in row blocks."""
    out = np.empty(len(Xa), dtype=np.int64)
    rows = max(1, _BLOCK_ELEMENTS // max(1, len(Ya)))
    for start in range(0, len(Xa), rows):
        out[start : start + rows] = np.argmin(Xa[start : start + rows] @ Ya.T, axis=1)
    return out


def pointmap_from_fmap(C, evecs_a, evecs_b, method="auto", queries=None):
    """Point map a -> b from a functional map ``C`` (k_a, k_b).

    Each vertex x of a gets the vertex y of b whose row of ``Phi_b C^T`` is nearest
    to the row x of ``Phi_a`` (ZoomOut convention). float32 eigenvectors are used
    as they are (the search runs in single precision anyway). ``queries``: the
    blas search's queries of ``evecs_a`` (:func:`_queries`, at least k_a + 1
    columns), when the caller keeps them.
    """
    ka, kb = C.shape
    method = _search_method(ka, method)
    if method != "blas":
        Y = evecs_b[:, :kb] @ np.asarray(C.T, dtype=evecs_b.dtype)
        return nearest_neighbors(evecs_a[:, :ka], Y, method=method)
    Xa = _queries(evecs_a[:, :ka]) if queries is None else queries[:, : ka + 1]
    return _nearest_augmented(Xa, _targets(evecs_b[:, :kb], C.T))


def fmap_from_pointmap(p2p, evecs_a, mass_a, evecs_b, k_a=None, k_b=None):
    """Functional map ``C_pi = Phi_a^T A_a Phi_b[p2p]`` of size (k_a, k_b)."""
    k_a = evecs_a.shape[1] if k_a is None else k_a
    k_b = evecs_b.shape[1] if k_b is None else k_b
    return (evecs_a[:, :k_a] * mass_a[:, None]).T @ evecs_b[p2p, :k_b]


def invert_map(q, spec_a, spec_b, pairs=None, method="auto"):
    """A point map a -> b (n_a,) from a map ``q`` (n_b,) b -> a, through functional maps.

    A helper for users who hold a map in the other direction; :func:`sfop.match`
    does not call it (its reverse hypotheses start from transposed functional maps).

    ``q``'s functional map ``C_q = Phi_b^+ Pi_q Phi_a`` (coefficients on a to
    coefficients on b) is, for a near-isometry, orthogonal, so its transpose is
    the functional map of the inverse; the point map is read from it as usual.
    With ``pairs=(idx_a, idx_b)`` only the vertices idx_a are mapped, among
    idx_b (the result then holds vertex indices of b for idx_a).
    """
    Cq = fmap_from_pointmap(np.asarray(q, dtype=np.int64), spec_b.evecs, spec_b.mass, spec_a.evecs)
    if pairs is None:
        return pointmap_from_fmap(Cq.T, spec_a.evecs, spec_b.evecs, method=method)
    ia, ib = pairs
    return ib[pointmap_from_fmap(Cq.T, spec_a.evecs[ia], spec_b.evecs[ib], method=method)]


def _cell_adjacency(faces, cell, n_cells):
    """(n_cells, n_cells) sparse boolean: cells that share a mesh edge, and each cell itself."""
    import scipy.sparse as sp

    u = cell[faces[:, [0, 1, 2]].ravel()]
    v = cell[faces[:, [1, 2, 0]].ravel()]
    i = np.r_[u, v, np.arange(n_cells)]
    j = np.r_[v, u, np.arange(n_cells)]
    A = sp.coo_matrix((np.ones(len(i), dtype=np.float32), (i, j)), shape=(n_cells, n_cells)).tocsr()
    A.data[:] = 1.0
    return A


def guided_pointmap(C, spec_a, spec_b, samples, p2p_samples):
    """Dense point map a -> b from ``C``, searched only where the samples went.

    Every vertex of a belongs to the cell of its nearest sample (in space); its
    match is searched among the vertices of b in the cells next to the targets
    of that cell's and the neighbouring cells' samples (one ring on each side),
    instead of among all of b: the cost is linear in the vertex count rather than
    quadratic. Exact whenever the true nearest row lies in that neighbourhood.

    C (k_a, k_b); spec_a, spec_b : spectra; samples : (idx_a, idx_b) vertex
    samples; p2p_samples : (len(idx_a),) vertices of b matched to the samples of a.
    Returns (n_a,) int64.
    """
    import scipy.sparse as sp

    ia, ib = (np.asarray(s, dtype=np.int64) for s in samples)
    ka, kb = C.shape
    cell_a = cKDTree(spec_a.vertices[ia]).query(spec_a.vertices, workers=-1)[1]
    cell_b = cKDTree(spec_b.vertices[ib]).query(spec_b.vertices, workers=-1)[1]
    Sa, Sb = len(ia), len(ib)
    Aa = _cell_adjacency(spec_a.faces, cell_a, Sa)
    Ab = _cell_adjacency(spec_b.faces, cell_b, Sb)
    target_cell = cell_b[np.asarray(p2p_samples, dtype=np.int64)]
    T = sp.csr_matrix((np.ones(Sa, dtype=np.float32), (np.arange(Sa), target_cell)), shape=(Sa, Sb))
    member = sp.csr_matrix(
        (np.ones(len(cell_b), dtype=np.float32), (cell_b, np.arange(len(cell_b)))), shape=(Sb, len(cell_b))
    )
    cand = ((Aa @ T) @ Ab) @ member  # (Sa, n_b): candidate vertices of b per cell of a
    cand = cand.tocsr()
    cand.sort_indices()
    # the rows of nearest_neighbors's blas search, [1, x] and [|y|^2, -2y], made once
    Xa, Ya = _queries(spec_a.evecs[:, :ka]), _targets(spec_b.evecs[:, :kb], C.T)
    order = np.argsort(cell_a, kind="stable")
    bounds = np.searchsorted(cell_a[order], np.arange(Sa + 1))
    out = np.empty(len(cell_a), dtype=np.int64)
    ptr, idx = cand.indptr, cand.indices
    for c in np.flatnonzero(bounds[1:] > bounds[:-1]):  # one small search per cell
        rows = order[bounds[c] : bounds[c + 1]]
        js = idx[ptr[c] : ptr[c + 1]]
        out[rows] = js[np.argmin(Xa[rows] @ Ya[js].T, axis=1)]
    return out
