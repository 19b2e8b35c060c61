"""Well-spread vertex samples, for refinement on a subset of vertices."""
import numpy as np


def farthest_point_sampling(V, n_samples, start=None):
    """Indices of ``n_samples`` vertices chosen greedily farthest apart (Euclidean).

    V (n, 3). The first sample is the vertex farthest from the centroid unless
    ``start`` is given, so the result is deterministic. Returns (n_samples,) int64.
    """
    V = np.asarray(V, dtype=np.float64)
    n = len(V)
    n_samples = min(int(n_samples), n)
    if start is None:
        start = int(np.argmax(((V - V.mean(axis=0)) ** 2).sum(axis=1)))
    idx = np.empty(n_samples, dtype=np.int64)
    idx[0] = start
    dist = ((V - V[start]) ** 2).sum(axis=1)
    for i in range(1, n_samples):
        idx[i] = int(np.argmax(dist))
        np.minimum(dist, ((V - V[idx[i]]) ** 2).sum(axis=1), out=dist)
    return idx
