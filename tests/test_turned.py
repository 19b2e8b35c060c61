"""The turned probe: a map composed with the source's half turn about its longest axis."""

import numpy as np
import pytest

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


def test_a_turned_probe_far_off_the_descriptors_stops_after_the_first_stage(example_paths):
    """On the contest's samples, the probe stops after the schedule's first stage when its
    samples' descriptor residual there is at least ``turned_stop`` times the winner's: it
    is then reported with that residual and ratio, and refined to the end below them; the
    map returned is the same either way (the probe never wins)."""
    import dataclasses

    from sfop.contest import ContestSettings
    from sfop.score import descriptor_residual

    A, B = sfop.prepare(example_paths[0]), sfop.prepare(example_paths[1])
    Va = A.spectrum.vertices

    def run(turned_stop):
        return sfop.match(A, B, contest_samples=400, contest=ContestSettings(turned_stop=turned_stop))

    go_on, always = run(np.inf), run(0.0)
    (probe,) = [h for h in go_on.hypotheses if h.turned]
    assert go_on.stopped == [] and go_on.report()["stopped"] == []
    assert not any(h.turned for h in always.hypotheses)
    (stopped,) = always.stopped
    assert always.report()["stopped"] == [dataclasses.asdict(stopped)]
    # the residual of the probe's first stage, each sample standing for the area nearest to it
    ia = probe.warm.pairs[0]
    cells = np.argmin(((Va[:, None] - Va[ia][None]) ** 2).sum(-1), axis=1)
    area = np.bincount(cells, weights=A.spectrum.mass, minlength=len(ia))
    assert stopped.descriptor == pytest.approx(
        descriptor_residual(A, B, probe.warm.cur, samples=ia, area=area), abs=1e-4
    )
    assert stopped.turned and stopped.ratio > 1.0  # it moves the descriptors more than the winner
    assert np.array_equal(always.p2p, go_on.p2p)
    assert run(1.05 * stopped.ratio).stopped == []
    assert run(0.95 * stopped.ratio).stopped == [stopped]
