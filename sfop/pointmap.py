"""Step 3: conversions between functional maps and point maps.

Convention: ``C`` (k_a, k_b) maps coefficients on the target b to coefficients on
the source a; a point map ``p2p`` (n_a,) gives for each vertex of a its vertex of b.
"""
import numpy as np
from scipy.spatial import cKDTree

KDTREE_MAX_DIM = 16
_BLOCK_ELEMENTS = 1 << 23  # entries of one distance block (64 MiB in float64)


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
    if method == "auto":
        method = "kdtree" if np.shape(X)[1] <= KDTREE_MAX_DIM else "blas"
    if method == "kdtree":
        X = np.ascontiguousarray(X, dtype=np.float64)
        Y = np.ascontiguousarray(Y, dtype=np.float64)
        return cKDTree(Y).query(X, k=1, workers=-1)[1].astype(np.int64)
    if method != "blas":
        raise ValueError(f"unknown nearest-neighbour method {method!r}")
    # single precision halves the cost; distances are only compared, never returned
    X32 = np.ascontiguousarray(X, dtype=np.float32)
    Y = np.ascontiguousarray(Y, dtype=np.float32)
    sq = np.einsum("ij,ij->i", Y, Y)
    out = np.empty(len(X32), dtype=np.int64)
    rows = max(1, _BLOCK_ELEMENTS // max(1, len(Y)))
    for start in range(0, len(X32), rows):
        block = X32[start:start + rows]
        d2 = block @ Y.T
        d2 *= -2.0
        d2 += sq[None, :]
        out[start:start + rows] = np.argmin(d2, axis=1)
    return out


def pointmap_from_fmap(C, evecs_a, evecs_b, method="auto"):
    """Point map a -> b from a functional map ``C`` (k_a, k_b).

    Each vertex x of a gets the vertex y of b whose row of ``Phi_b C^T`` is nearest
    to the row x of ``Phi_a`` (ZoomOut convention).
    """
    ka, kb = C.shape
    return nearest_neighbors(evecs_a[:, :ka], evecs_b[:, :kb] @ C.T, method=method)


def fmap_from_pointmap(p2p, evecs_a, mass_a, evecs_b, k_a=None, k_b=None):
    """Functional map ``C_pi = Phi_a^T A_a Phi_b[p2p]`` of size (k_a, k_b)."""
    k_a = evecs_a.shape[1] if k_a is None else k_a
    k_b = evecs_b.shape[1] if k_b is None else k_b
    return (evecs_a[:, :k_a] * mass_a[:, None]).T @ evecs_b[p2p, :k_b]
