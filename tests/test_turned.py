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

    from sfop.ranking import ContestSettings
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


class Four:
    """Four points a unit apart, a quarter of the area each: the maps below are apart
    (UNSURE_APART) wherever they differ."""

    mass = np.full(4, 0.25)
    vertices = np.eye(4)[:, :3]


def test_the_turned_probe_wins_a_tie_that_two_starts_decide(make_hypothesis):
    """The best map and its turned probe score alike; another start reached the turned
    map, none reached the best's: the turned map wins, and the pair stays unsure, naming
    the map it was turned from. One start more on the best's side, and it is a tie again."""
    from sfop.ranking import ContestSettings, Ranking

    right, turned_map = np.array([0, 1, 2, 3]), np.array([1, 0, 3, 2])
    best = make_hypothesis(turned_map, 1.012, 0.07, descriptor=0.038)
    probe = make_hypothesis(right, 1.014, 0.07, descriptor=0.030, turned=True)
    torn = make_hypothesis(right.copy(), 1.39, 0.07, descriptor=0.039)  # an independent start, torn
    s = ContestSettings()
    r = Ranking([torn, best, probe], Four, Four, s)
    assert r.winner is probe
    (line,) = r.doubts()
    assert line.startswith("the map turned front to back from a->b k0=20 wins, as another start reached it")
    # without the other start, the turned probe is only a doubt
    r = Ranking([best, probe], Four, Four, s)
    assert r.winner is best and "the map turned front to back" in r.doubts()[0]
    # a second start at the best's map: two against one no more
    twin = make_hypothesis(turned_map.copy(), 1.30, 0.07, descriptor=0.04)
    assert Ranking([torn, twin, best, probe], Four, Four, s).winner is best
    # a probe that does not tie does not win
    far = make_hypothesis(right, 1.2, 0.07, descriptor=0.030, turned=True)
    assert Ranking([torn, best, far], Four, Four, s).winner is best


def test_the_turned_probe_is_judged_at_the_winners_resolution():
    """With the contest on its own samples, the turned probe is refined again at the
    match's resolution before it is compared with the winner (on the samples a turned map
    can look far worse than it is), as the winner is."""
    a, b, _ = half_turn_pair()
    A, B = sfop.prepare(a, k=60), sfop.prepare(b, k=60)
    res = sfop.match(A, B, contest_samples=300)
    (probe,) = [h for h in res.hypotheses if h.turned]
    assert not res.winner.turned
    assert res.winner.n_samples == 0 and probe.n_samples == 0  # every vertex, both
    assert any(h.n_samples == 300 for h in res.hypotheses)  # the contest did run on samples
    assert abs(probe.quality.value - res.winner.quality.value) < 0.02


def test_a_turned_probe_that_scores_better_is_a_doubt_not_the_winner(make_hypothesis):
    """The probe scores better than the best map, even by more than the margin: it is a
    doubt when it keeps the descriptors better than the best (``turned_descriptor``), and
    nothing when it moves them more; it never wins on scores."""
    from sfop.ranking import ContestSettings, Ranking

    right, turned_map = np.array([0, 1, 2, 3]), np.array([1, 0, 3, 2])
    best = make_hypothesis(turned_map, 1.10, 0.05, descriptor=0.100)  # scores 1.15

    def ranking(value, descriptor):
        probe = make_hypothesis(right, value - 0.05, 0.05, descriptor=descriptor, turned=True)
        return Ranking([best, probe], Four, Four, ContestSettings())

    for value in (1.12, 1.135, 1.16):  # better by more than the margin, within it, worse within it
        r = ranking(value, 0.090)
        assert r.winner is best and "the map turned front to back" in r.doubts()[0]
        assert ranking(value, 0.110).doubts() == []  # it moves the descriptors more
    assert ranking(1.175, 0.090).doubts() == []  # worse by more than the margin
