"""Well-spread vertex samples, for refinement on a subset of vertices."""

from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from .pointmap import nearest_neighbors


class SamplePairs(NamedTuple):
    """Samples of both shapes of a pair: ``a`` (n_a_samples,) vertex indices of the source,
    ``b`` of the target. A refinement on them runs on the rows of these vertices only;
    it unpacks as ``idx_a, idx_b``."""

    a: np.ndarray
    b: np.ndarray


def farthest_point_sampling(V, n_samples, start=None):
    """Indices of ``n_samples`` vertices chosen greedily farthest apart (Euclidean).

    V (n, 3). The first sample is the vertex farthest from the centroid unless
    ``start`` is given, so the result is deterministic. Returns (n_samples,) int64.

    Each new sample can only bring closer the vertices within the current largest
    distance of it (every vertex is at most that far from the samples so far), so
    only those, found in a k-d tree, are updated: the greedy result is exactly that
    of updating every vertex, at a fraction of the work once the samples are dense.
    """
    V = np.asarray(V, dtype=np.float64)
    n = len(V)
    n_samples = min(int(n_samples), n)
    if start is None:
        start = int(np.argmax(((V - V.mean(axis=0)) ** 2).sum(axis=1)))
    idx = np.empty(n_samples, dtype=np.int64)
    if not n_samples:
        return idx
    idx[0] = start
    tree = cKDTree(V)
    x, y, z = (np.ascontiguousarray(V[:, c]) for c in range(3))
    dist = np.full(n, np.inf)
    near = slice(None)  # the vertices the new sample may bring closer
    for i in range(n_samples):
        if i:
            idx[i] = j = int(np.argmax(dist))
            # a hair above the largest distance: the tree's rounding never drops a vertex
            near = np.asarray(tree.query_ball_point(V[j], np.sqrt(dist[j]) * (1 + 1e-9)), dtype=np.int64)
        px, py, pz = V[idx[i]]
        # squared distances to the new sample, summed as (x, y, z) always
        d = (x[near] - px) ** 2
        d += (y[near] - py) ** 2
        d += (z[near] - pz) ** 2
        dist[near] = np.minimum(dist[near], d)
    return idx


def sample_area(spectrum, samples):
    """(m,) the area of a shape nearest to each of its vertices ``samples`` (summing to
    its area): the weight each sample stands for in an integral over the shape.

    spectrum : :class:`sfop.spectrum.Spectrum` (vertices and lumped mass). samples : (m,) int.
    """
    V = spectrum.vertices
    cells = nearest_neighbors(V, V[samples], "kdtree")
    return np.bincount(cells, weights=spectrum.mass, minlength=len(samples))


def sample_pairs(shape_a, shape_b, n, landmarks=None):
    """:class:`SamplePairs` of the first ``n`` farthest-point samples of two
    :class:`sfop.Shape` (working meshes), each followed by the ``landmarks``' vertices
    (:class:`sfop.landmarks.Landmarks` on the working meshes) not among them."""
    ia, ib = shape_a.fps(n), shape_b.fps(n)
    if landmarks is not None:
        ia, ib = _with(ia, landmarks.a), _with(ib, landmarks.b)
    return SamplePairs(ia, ib)


def _with(idx, vertices):
    """Samples ``idx`` and then the ``vertices`` not among them."""
    return np.concatenate([idx, vertices[~np.isin(vertices, idx)]])
