"""The turned probe: a map composed with the source's half turn about its longest axis."""

import numpy as np

import sfop
from sfop.geometry import icosphere
from sfop.symmetry import turn_map


def bumped(D, bumps):
    r = np.ones(len(D))
    for d, h in bumps:
        d = np.asarray(d) / np.linalg.norm(d)
        r += h * np.exp(-(1 - D @ d) / 0.08)
    return D * r[:, None] * [0.7, 0.5, 1.6]  # the longest axis: z


def test_turn_map_is_the_half_turn_about_the_longest_axis():
    D, F = icosphere(3)
    V = D * [0.7, 0.5, 1.6]
    spec = sfop.prepare((V, F), k=20).spectrum
    R = turn_map(spec)
    W = spec.vertices
    c = spec.mass @ W
    turned = (W - c) * [-1, -1, 1] + c
    assert np.linalg.norm(W[R] - turned, axis=1).max() < 0.05
    assert np.array_equal(R[R], np.arange(len(R)))  # a half turn, twice: every vertex back


def half_turn_pair():
    """A shape the half turn about z maps onto itself (two bumps it swaps; no mirror does)
    and a shuffled copy: ``(V, F), (V', F'), inv``, vertex i of the first at inv[i] of the
    second. The right map and the turned one are both isometries."""
    D, F = icosphere(3)
    V = bumped(
        D,
        [
            ((1.0, 0.4, 0.3), 0.5),
            ((-1.0, -0.4, 0.3), 0.5),
            ((0.2, 0.9, -0.6), 0.3),
            ((-0.2, -0.9, -0.6), 0.3),
        ],
    )
    perm = np.random.default_rng(5).permutation(len(V))
    inv = np.argsort(perm)
    return (V, F), (V[perm], inv[F]), inv


def test_a_shape_that_the_half_turn_maps_onto_itself_is_doubted():
    """Matched to a shuffled copy of itself, the turned map never wins, and the match
    says it cannot tell it from the right one."""
    a, b, _ = half_turn_pair()
    A, B = sfop.prepare(a, k=60), sfop.prepare(b, k=60)
    res = sfop.match(A, B)
    turned = [h for h in res.hypotheses if h.turned]
    assert len(turned) == 1 and not res.winner.turned
    assert abs(turned[0].quality.value - res.winner.quality.value) < 0.02
    assert any("turned front to back" in line for line in res.unsure)
    assert res.confidence.level == "low"


def test_the_turned_probe_of_an_asymmetric_shape_loses_without_doubt(example_paths):
    res = sfop.match(*example_paths)
    (turned,) = [h for h in res.hypotheses if h.turned]
    assert turned.quality.value > res.winner.quality.value + 0.1
    assert res.unsure == [] and res.confidence.level == "high"
