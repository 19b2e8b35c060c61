"""Part recombination: the winner with another map on the parts where they are apart."""

import numpy as np
import pytest
from test_turned import bumped

import sfop
from sfop.contest import extend
from sfop.geometry import icosphere
from sfop.init import InitSettings
from sfop.ranking import ContestSettings, Hypothesis
from sfop.recombine import apart_parts, best_composite
from sfop.result import Timings
from sfop.score import map_score
from sfop.settle import Run
from sfop.starts import Seen, donors
from sfop.starts import torn as torn_start


@pytest.fixture(scope="module")
def pair():
    """A bumpy shape and a shuffled copy (vertex i at inv[i]), a map right but on its two
    end caps (each sent to the other end: torn there), and the caps."""
    D, F = icosphere(3)
    V = bumped(D, [((1.0, 0.4, 0.3), 0.5), ((-0.3, -0.9, -0.5), 0.3), ((0.2, 0.8, 0.9), 0.4)])
    perm = np.random.default_rng(3).permutation(len(V))
    inv = np.argsort(perm)
    A, B = sfop.prepare((V, F), k=60), sfop.prepare((V[perm], inv[F]), k=60)
    z = A.spectrum.vertices[:, 2]
    top, bottom = z > 0.75 * z.max(), z < 0.75 * z.min()
    torn = inv.copy()
    torn[top] = inv[np.argmin(z)]
    torn[bottom] = inv[np.argmax(z)]
    return A, B, inv, torn, top, bottom


def share(A, mask):
    return A.spectrum.mass[mask].sum() / A.spectrum.mass.sum()


def test_the_parts_where_two_maps_are_apart_are_the_connected_regions(pair):
    A, B, right, torn, top, bottom = pair
    parts = apart_parts(A.spectrum, B.spectrum, right, torn, 0.1, least=0.0)
    assert len(parts) == 2
    assert {tuple(np.flatnonzero(p.mask)) for p in parts} == {
        tuple(np.flatnonzero(top)),
        tuple(np.flatnonzero(bottom)),
    }
    assert sorted(p.share for p in parts) == pytest.approx(sorted([share(A, top), share(A, bottom)]))
    assert parts[0].share >= parts[1].share  # largest first
    small = min(share(A, top), share(A, bottom))
    assert len(apart_parts(A.spectrum, B.spectrum, right, torn, 0.1, least=small + 1e-6)) == 1
    assert apart_parts(A.spectrum, B.spectrum, right, right, 0.1) == []


def test_the_best_composite_takes_the_other_map_where_it_mends_a_tear(pair):
    A, B, right, torn, top, bottom = pair
    c = best_composite(A.spectrum, B.spectrum, torn, right, 0.1, donor="right")
    assert np.array_equal(c.p2p, right) and c.parts == 2 and c.donor == "right"
    assert c.share == pytest.approx(share(A, top) + share(A, bottom))
    assert c.score.value < map_score(A.spectrum, B.spectrum, torn).value - 0.1
    one = np.where(top, right, torn)  # one cap mended: between the two
    assert (
        c.score.value
        < map_score(A.spectrum, B.spectrum, one).value
        < map_score(A.spectrum, B.spectrum, torn).value
    )
    assert best_composite(A.spectrum, B.spectrum, right, right, 0.1) is None


def hypothesis_of(A, B, p2p):
    return Hypothesis(
        direction="a->b",
        k0=20,
        orientation=1.0,
        flipped=False,
        quality=map_score(A.spectrum, B.spectrum, p2p),
        stretch=1.0,
        p2p=p2p,
        C=None,
        C0=np.eye(20),
        start=p2p,
    )


def run_for(settings=None):
    return Run(
        schedule=sfop.get_schedule("zoomout"),
        nn_method="auto",
        unflip=True,
        timings=Timings(),
        settings=settings or ContestSettings(),
    )


def test_a_winner_torn_on_parts_loses_to_its_composite_with_a_map_right_there(pair):
    A, B, right, torn, top, bottom = pair
    hyps = [hypothesis_of(A, B, torn), hypothesis_of(A, B, right[np.arange(len(right))[::-1]])]
    # the donor is right on the caps only: everywhere else another (wrong) map
    donor = np.where(top | bottom, right, hyps[1].p2p)
    hyps[1] = hypothesis_of(A, B, donor)
    out, chosen = extend(A, B, hyps, 0, run_for(), InitSettings())
    assert len(out) == 3 and chosen == 2
    h = out[2]
    assert h.parts == pytest.approx(share(A, top) + share(A, bottom), abs=0.02)
    Vb = B.spectrum.vertices
    assert np.linalg.norm(Vb[h.p2p] - Vb[right], axis=1).mean() < 0.02  # refined: the right map
    assert h.quality.value < hyps[0].quality.value - 0.1


def test_recombination_is_searched_only_for_a_torn_winner_and_when_asked(pair):
    A, B, right, torn, top, bottom = pair
    hyps = [hypothesis_of(A, B, torn), hypothesis_of(A, B, right)]
    above = ContestSettings(recombine_dirichlet=hyps[0].quality.dirichlet + 0.01)
    assert extend(A, B, hyps, 0, run_for(above), InitSettings()) == (hyps, 0)
    assert extend(A, B, hyps, 0, run_for(), InitSettings(recombine=False)) == (hyps, 0)
    # a winner that no composite beats by more than the margin stays
    out, chosen = extend(
        A, B, [hyps[1], hyps[0]], 0, run_for(ContestSettings(recombine_dirichlet=0.0)), InitSettings()
    )
    assert chosen == 0 and len(out) == 2


def test_the_donors_are_the_other_hypotheses_and_both_directions_candidates(pair):
    A, B, right, torn, top, bottom = pair
    hyps = [hypothesis_of(A, B, torn), hypothesis_of(A, B, right)]
    run = run_for()
    out = donors(Seen(A, B, InitSettings(), run, hyps, chosen=0))
    labels, turned = [d[0] for d in out], [d[3] for d in out]
    n = len(InitSettings().candidates)
    assert labels[:2] == ["hypothesis 1", "the winner turned"] and len(labels) == 2 + 2 * n
    assert turned[:3] == [False, True, False] and sum(turned) == 1  # its parts: cut_parts
    assert sum("candidate b->a" in x for x in labels) == n and set(run.ranked) == {"a->b", "b->a"}
    forward = [
        d[0] for d in donors(Seen(A, B, InitSettings(directions="forward"), run_for(), hyps, chosen=0))
    ]
    assert forward == labels[: 2 + n]  # "forward": never the reverse direction


def test_a_composite_that_still_looks_torn_does_not_win(pair):
    A, B, right, torn, top, bottom = pair
    hyps = [hypothesis_of(A, B, torn), hypothesis_of(A, B, right)]
    every_map_torn = ContestSettings(suspect_dirichlet=0.5)
    out, chosen = extend(A, B, hyps, 0, run_for(every_map_torn), InitSettings())
    # the composite, then the winner with its torn parts placed again: each refined and
    # kept among the hypotheses, neither chosen
    assert len(out) == 4 and chosen == 0
    assert out[2].quality.value < hyps[0].quality.value - 0.1
    assert out[3].parts == pytest.approx(share(A, top) + share(A, bottom), abs=0.02)


def test_a_half_turned_winner_is_mended_by_its_turn_on_a_half_across_the_long_axis(pair):
    """The winner right on the upper half and turned front to back on the lower one
    (orientation kept: no flip to undo) is apart from its own half turn nearly
    everywhere, so the connected parts of apart_parts are one; across the long axis,
    the turn's lower half is right, and the best such composite is the right map but
    for a strip at the seam."""
    from sfop.recombine import cut_parts
    from sfop.symmetry import long_axis, turn_map

    A, B, right, torn, top, bottom = pair
    z = A.spectrum.vertices[:, 2]  # the longest axis of the shape
    R = turn_map(A.spectrum)
    half = np.where(z < 0, right[R], right)
    donor = half[R]  # the winner turned: right below, turned above
    Vb = B.spectrum.vertices
    off = np.linalg.norm(Vb[half] - Vb[right], axis=1) > 0.1
    parts = cut_parts(A.spectrum, B.spectrum, half, donor, 0.1)
    assert 2 <= len(parts) <= 18 and all(p.share >= 0.02 for p in parts)
    far = np.linalg.norm(Vb[half] - Vb[donor], axis=1) > 0.1
    assert all(not (p.mask & ~far).any() for p in parts)  # only where the two are apart
    c, axis = long_axis(A.spectrum)
    h = (A.spectrum.vertices - c) @ axis
    for p in parts:  # the apart vertices on one side of a plane across the axis
        rest = h[far & ~p.mask]
        assert rest.size == 0 or h[p.mask].max() < rest.min() or h[p.mask].min() >= rest.max()
    c = best_composite(A.spectrum, B.spectrum, half, donor, 0.1, cut=True)
    still = np.linalg.norm(Vb[c.p2p] - Vb[right], axis=1) > 0.1
    assert share(A, still) < 0.25 * share(A, off)
    assert c.parts == 1 and c.score.value < map_score(A.spectrum, B.spectrum, half).value - 0.1
    # the connected parts alone: the donor everywhere it differs, the turned map
    whole = best_composite(A.spectrum, B.spectrum, half, donor, 0.1)
    assert whole is None or whole.score.value > c.score.value


def test_the_parts_a_map_tears_off_are_its_pieces_cut_at_its_long_image_edges(pair):
    from sfop.recombine import torn_parts

    A, B, right, torn, top, bottom = pair
    main, parts = torn_parts(A.spectrum, B.spectrum, torn, 0.1, least=0.0)
    assert {tuple(np.flatnonzero(p.mask)) for p in parts} == {
        tuple(np.flatnonzero(top)),
        tuple(np.flatnonzero(bottom)),
    }
    assert np.array_equal(main, ~(top | bottom))
    assert parts[0].share >= parts[1].share
    assert sum(p.share for p in parts) == pytest.approx(share(A, top) + share(A, bottom))
    # a right map tears nothing off; nor do parts below ``least``
    main, parts = torn_parts(A.spectrum, B.spectrum, right, 0.1)
    assert parts == [] and main.all()
    small = min(share(A, top), share(A, bottom))
    assert len(torn_parts(A.spectrum, B.spectrum, torn, 0.1, least=small + 1e-6)[1]) == 1


def test_torn_parts_placed_again_from_their_distances_to_the_rest_are_right(pair):
    """An isometric (shuffled) copy: every vertex's distances along the surface to
    samples of the part the map has right are its image's distances to their images,
    so the caps come back exactly, whatever the map sent them to."""
    from sfop.recombine import replaced

    A, B, right, torn, top, bottom = pair
    caps = top | bottom
    out = replaced(A.spectrum, B.spectrum, torn, ~caps, caps)
    assert np.array_equal(out[~caps], torn[~caps])  # the rest is left as it was
    assert (out[caps] == right[caps]).mean() > 0.95
    Vb = B.spectrum.vertices
    assert np.linalg.norm(Vb[out] - Vb[right], axis=1).max() < 0.05
    assert not np.array_equal(torn, out)  # a copy: the input map is unchanged
    assert (torn[top] == right[np.argmin(A.spectrum.vertices[:, 2])]).all()


def test_a_winner_torn_where_no_map_is_right_is_mended_by_its_parts_placed_again(pair):
    def replace_torn(*args):
        return extend(*args, generators=(torn_start,))

    A, B, right, torn, top, bottom = pair
    hyps = [hypothesis_of(A, B, torn)]
    out, chosen = replace_torn(A, B, hyps, 0, run_for(), InitSettings())
    assert len(out) == 2 and chosen == 1
    h = out[1]
    assert h.parts == pytest.approx(share(A, top) + share(A, bottom))
    Vb = B.spectrum.vertices
    assert np.linalg.norm(Vb[h.p2p] - Vb[right], axis=1).mean() < 0.02
    assert h.quality.value < hyps[0].quality.value - 0.1
    # searched only for a torn winner: a right one, or a threshold above the winner's ratio
    assert replace_torn(A, B, [hypothesis_of(A, B, right)], 0, run_for(), InitSettings())[1] == 0
    above = ContestSettings(recombine_dirichlet=hyps[0].quality.dirichlet + 0.01)
    assert replace_torn(A, B, hyps, 0, run_for(above), InitSettings()) == (hyps, 0)
