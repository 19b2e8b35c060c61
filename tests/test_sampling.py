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


def _full_update(V, n, start):
    """Every vertex's distance updated at every sample (what the k-d tree prunes)."""
    dist = np.full(len(V), np.inf)
    idx = [start]
    for i in range(n):
        if i:
            idx.append(int(np.argmax(dist)))
        p = V[idx[-1]]
        d = (V[:, 0] - p[0]) ** 2
        d += (V[:, 1] - p[1]) ** 2
        d += (V[:, 2] - p[2]) ** 2
        dist = np.minimum(dist, d)
    return np.array(idx)


def test_farthest_point_sampling_dense_on_a_mesh_with_ties(mesh_a):
    V = mesh_a[0]
    # repeated vertices and a regular grid: many exactly equal distances
    grid = np.stack(np.meshgrid(*[np.arange(6.0)] * 3), axis=-1).reshape(-1, 3) * 0.1
    for pts in (V, np.vstack([V, V[:300]]), grid):
        idx = farthest_point_sampling(pts, len(pts) // 2, start=5)
        assert np.array_equal(idx, _full_update(pts, len(pts) // 2, 5))


def test_shape_samples_serve_every_smaller_request_and_keep_a_longer_one(mesh_a):
    # prepare stores the contest's samples (the probes' are their first ones); a longer
    # request is sampled once and kept, and every answer is the greedy result itself
    import sfop
    from sfop.constants import CONTEST_SAMPLES

    shape = sfop.prepare(mesh_a, k=20)
    V = shape.spectrum.vertices
    n = min(CONTEST_SAMPLES, len(V) - 1)
    assert len(shape.samples) >= n
    np.testing.assert_array_equal(shape.fps(n), farthest_point_sampling(V, n))
    shape.samples = shape.samples[:100]
    longer = shape.fps(300)
    assert len(shape.samples) == 300 and np.array_equal(shape.samples, longer)  # kept
    np.testing.assert_array_equal(longer, farthest_point_sampling(V, 300))
    np.testing.assert_array_equal(shape.fps(250), longer[:250])
