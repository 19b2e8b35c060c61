"""Sparse correspondences: the tips of a shape and their consistent assignments."""

import numpy as np
import pytest

import sfop
from sfop.geometry import icosphere
from sfop.landmarks import Landmarks
from sfop.ranking import ContestSettings
from sfop.sparse import Extremities, consistent_sets, extremities

# five bumps of different lengths on a sphere: no symmetry maps the tips onto each other
DIRECTIONS = np.array([[1, 0, 0], [-0.3, 1, 0.2], [-0.4, -0.6, 0.7], [0.1, -0.3, -1], [-1, 0.2, -0.3]], float)
LENGTHS = np.array([1.6, 1.2, 0.9, 1.4, 0.7])


def star(level=4):
    """A sphere with five bumps (V, F): tips at the bumps that stand out."""
    V, F = icosphere(level)
    V = V / np.linalg.norm(V, axis=1, keepdims=True)
    dirs = DIRECTIONS / np.linalg.norm(DIRECTIONS, axis=1, keepdims=True)
    r = 1 + (LENGTHS[None] * np.exp(-(1 - V @ dirs.T) / 0.03)).sum(axis=1)
    return V * r[:, None], F


def moved_copy(V, F, seed=0):
    """V rotated, scaled and moved, its vertices shuffled: (V2, F2, perm), V2[i] = V[perm[i]] moved."""
    rng = np.random.default_rng(seed)
    perm = rng.permutation(len(V))
    R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    return 2.5 * V[perm] @ R.T + np.array([3.0, -1.0, 2.0]), np.argsort(perm)[F], perm


@pytest.fixture(scope="module")
def star_pair():
    V, F = star()
    V2, F2, perm = moved_copy(V, F)
    return sfop.prepare((V, F)), sfop.prepare((V2, F2)), perm


def test_tips_are_the_bumps(star_pair):
    sa, _, _ = star_pair
    e = extremities(sa.spectrum)
    V = sa.spectrum.vertices
    dirs = DIRECTIONS / np.linalg.norm(DIRECTIONS, axis=1, keepdims=True)
    centre = V.mean(axis=0)
    toward = (V[e.vertices] - centre) / np.linalg.norm(V[e.vertices] - centre, axis=1, keepdims=True)
    # every tip is at the top of one bump, each bump at most once, the longest bumps found
    bump = np.argmax(toward @ dirs.T, axis=1)
    assert len(e) >= 3 and len(set(bump)) == len(e)
    assert (np.max(toward @ dirs.T, axis=1) > 0.99).all()
    assert {0, 3}.issubset(set(bump))
    assert np.all(np.diff(e.agd) <= 0)  # the highest first
    assert e.distances.shape == (len(e), len(e)) and np.allclose(e.distances, e.distances.T)


def test_shuffled_copy_gets_its_own_tips_back(star_pair):
    sa, sb, perm = star_pair
    ea, eb = extremities(sa.spectrum), extremities(sb.spectrum)
    assert sorted(perm[eb.vertices]) == sorted(ea.vertices)
    sets = consistent_sets(ea, eb)
    assert sets, "no consistent set on an isometric copy"
    best = sets[0]
    # the best set sends every tip onto its own copy, with no distortion
    assert np.array_equal(perm[best.landmarks.b], best.landmarks.a)
    assert best.distortion < 1e-6
    # the others (if any) distort the distances more
    assert all(s.distortion > best.distortion for s in sets[1:])


def test_symmetric_assignments_are_kept_apart():
    # four tips at the corners of a rectangle: its symmetries keep every distance
    D = np.array([[0, 1, 2, 2.2], [1, 0, 2.2, 2], [2, 2.2, 0, 1], [2.2, 2, 1, 0]], float)
    e = Extremities(np.arange(4), np.ones(4), D)
    sets = consistent_sets(e, e)
    maps = {tuple(s.landmarks.b) for s in sets}
    assert {(0, 1, 2, 3), (1, 0, 3, 2), (2, 3, 0, 1), (3, 2, 1, 0)} <= maps
    assert all(s.distortion < 1e-9 for s in sets[:4])
    assert all(isinstance(s.landmarks, Landmarks) for s in sets)


def test_sphere_has_no_tips_and_no_sparse_start():
    V, F = icosphere(4)
    s = sfop.prepare((V, F))
    assert len(extremities(s.spectrum)) == 0
    assert consistent_sets(extremities(s.spectrum), extremities(s.spectrum)) == []
    # every winner torn enough, the contest asks for sparse starts: none, and no error
    res = sfop.match(s, s, contest=ContestSettings(sparse_dirichlet=0.0))
    assert all(h.source == "descriptors" for h in res.hypotheses)
    assert len(res.p2p) == len(V)


def test_too_few_tips_give_no_set():
    D = np.array([[0, 1.0], [1.0, 0]])
    e = Extremities(np.arange(2), np.ones(2), D)
    assert consistent_sets(e, e) == []


def test_sparse_starts_join_the_contest_and_the_report_names_them(star_pair):
    # every winner torn enough (no Dirichlet ratio is below 0): the contest asks for
    # sparse starts; on the star and its moved, shuffled copy the map is the copy's own
    # whichever kind wins, and the report says which kind each hypothesis came from
    sa, sb, perm = star_pair
    res = sfop.match(sa, sb, contest=ContestSettings(sparse_dirichlet=0.0))
    sources = [h.source for h in res.hypotheses] + [m.source for m in res.merged]
    assert "sparse" in sources
    assert all(h.anchors is not None for h in res.hypotheses if h.source == "sparse")
    assert np.mean(res.p2p == np.argsort(perm)) > 0.9
    report = res.report()
    assert [h["source"] for h in report["hypotheses"]] == [h.source for h in res.hypotheses]
    # with the sparse starts off, none
    off = sfop.match(sa, sb, contest=ContestSettings(sparse_dirichlet=0.0), init={"sparse": False})
    assert all(h.source == "descriptors" for h in off.hypotheses)


def _hypothesis(p2p, value, source="sparse"):
    from sfop.ranking import Hypothesis
    from sfop.score import MapScore

    return Hypothesis(
        direction="a->b",
        k0=30,
        orientation=1.0,
        flipped=False,
        quality=MapScore(value, 0.0),
        stretch=1.0,
        p2p=np.asarray(p2p),
        C=None,
        C0=None,
        start=None,
        source=source,
    )


def test_sparse_maps_that_tie_do_not_win():
    from types import SimpleNamespace

    from sfop.ranking import Ranking

    n = 10
    spec_a = SimpleNamespace(mass=np.full(n, 1.0 / n))
    spec_b = SimpleNamespace(vertices=np.arange(n, dtype=float)[:, None] * np.array([[1.0, 0, 0]]))
    right, turn = np.arange(n), np.arange(n)[::-1]
    torn = _hypothesis(right, 1.5, source="descriptors")
    # a sparse map and its turn, alike in score: neither wins, the descriptor map does
    tie = [_hypothesis(right, 1.21), _hypothesis(turn, 1.20)]
    ranking = Ranking([torn] + tie, spec_a, spec_b)
    assert ranking.undecided(tie[0]) and ranking.undecided(tie[1]) and not ranking.undecided(torn)
    assert ranking.winner is torn
    # clearly better than its turn: it wins
    clear = [_hypothesis(right, 1.10), _hypothesis(turn, 1.20)]
    ranking = Ranking([torn] + clear, spec_a, spec_b)
    assert not ranking.undecided(clear[0]) and ranking.undecided(clear[1])
    assert ranking.winner is clear[0]
    # the same map twice is no tie
    same = [_hypothesis(right, 1.21), _hypothesis(right, 1.20)]
    assert not Ranking([torn] + same, spec_a, spec_b).undecided(same[0])


def test_reanchored_starts_keep_spread_points_of_the_map(star_pair):
    import contextlib
    from types import SimpleNamespace

    from sfop.constants import REANCHOR_POINTS
    from sfop.starts import Seen, Start, reanchored

    sa, sb, perm = star_pair
    inv = np.argsort(perm)
    h = _hypothesis(inv, 1.0)
    h.C_start = np.eye(20)
    run = SimpleNamespace(timings=SimpleNamespace(stage=lambda name: contextlib.nullcontext()))
    seen = Seen(sa, sb, None, run, [h], [Start({}, C=np.eye(20))])
    (start,) = reanchored(seen)
    lm = start.fields["anchors"]
    assert np.array_equal(lm.a, sa.fps(REANCHOR_POINTS)) and np.array_equal(lm.b, inv[lm.a])
    assert start.parent == 0 and start.fields["source"] == "sparse" and start.C.shape == (20, 20)
    # a start made this way is not re-anchored again, nor is a descriptor hypothesis
    assert reanchored(Seen(sa, sb, None, run, [h], [start])) == []
    d = _hypothesis(inv, 1.0, source="descriptors")
    assert reanchored(Seen(sa, sb, None, run, [d], [Start({})])) == []
