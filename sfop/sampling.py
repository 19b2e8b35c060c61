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
    x, y, z = (np.ascontiguousarray(V[:, c]) for c in range(3))
    dist = np.full(n, np.inf)
    d, t = np.empty(n), np.empty(n)
    for i in range(n_samples):
        if i:
            idx[i] = int(np.argmax(dist))
        px, py, pz = V[idx[i]]
        # squared distance to the new sample, in place (no (n, 3) temporaries)
        np.subtract(x, px, out=d)
        np.multiply(d, d, out=d)
        np.subtract(y, py, out=t)
        np.multiply(t, t, out=t)
        d += t
        np.subtract(z, pz, out=t)
        np.multiply(t, t, out=t)
        d += t
        np.minimum(dist, d, out=dist)
    return idx
