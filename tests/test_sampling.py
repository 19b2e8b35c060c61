import numpy as np

from sfop.sampling import farthest_point_sampling


def _greedy_reference(V, n, start):
    """The definition, with an (n, n) distance matrix: each sample maximises the
    distance to the samples before it."""
    D = ((V[:, None, :] - V[None, :, :]) ** 2).sum(axis=2)
    idx = [start]
    for _ in range(n - 1):
        idx.append(int(np.argmax(D[:, idx].min(axis=1))))
    return np.array(idx)


def test_farthest_point_sampling_follows_the_definition():
    V = np.random.default_rng(3).standard_normal((400, 3)) * [3.0, 1.0, 0.2]
    idx = farthest_point_sampling(V, 60)
    start = int(np.argmax(((V - V.mean(axis=0)) ** 2).sum(axis=1)))
    assert idx[0] == start
    assert np.array_equal(idx, _greedy_reference(V, 60, start))
    assert len(set(idx.tolist())) == 60


def test_farthest_point_sampling_start_and_size_clipped():
    V = np.random.default_rng(4).random((50, 3))
    idx = farthest_point_sampling(V, 80, start=7)
    assert idx[0] == 7 and len(idx) == 50
    assert sorted(idx.tolist()) == list(range(50))
