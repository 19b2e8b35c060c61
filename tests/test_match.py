import dataclasses

import numpy as np
import pytest

import sfop
from sfop.evaluate import geodesic_error
from sfop.pointmap import fmap_from_pointmap, invert_map, pointmap_from_fmap
from sfop.refine import refine
from sfop.spectrum import Spectrum, spectrum


def rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


def test_shuffled_copy_is_matched_back(mesh_a):
    V, F = mesh_a
    perm = np.random.default_rng(0).permutation(len(V))
    inv = np.argsort(perm)  # new vertex j is old vertex perm[j]
    res = sfop.match((V, F), (V[perm], inv[F]))
    truth = inv  # old vertex i sits at new index inv[i]
    assert (res.p2p == truth).mean() > 0.95
    err = geodesic_error(res.p2p, V[perm], inv[F], np.arange(len(V)), truth)
    assert err.mean < 0.005


def test_rigid_motion_and_bend(mesh_a):
    V, F = mesh_a
    z = V[:, 2]
    a = 0.3 * (z - z.min()) / np.ptp(z)  # a small twist: mildly non-rigid
    Vb = np.c_[np.cos(a) * V[:, 0] - np.sin(a) * V[:, 1], np.sin(a) * V[:, 0] + np.cos(a) * V[:, 1], z]
    Vb = Vb @ rotation(5).T * 2.0 + [3.0, -1.0, 0.5]
    perm = np.random.default_rng(1).permutation(len(V))
    inv = np.argsort(perm)
    res = sfop.match((V, F), (Vb[perm], inv[F]))
    err = geodesic_error(res.p2p, Vb[perm], inv[F], np.arange(len(V)), inv)
    assert err.mean < 0.01


def test_example_pair_accuracy(example_paths, example_error):
    res = sfop.match(*example_paths)
    assert example_error(res.p2p) < 0.05
    t = res.timings
    assert min(t.spectrum_a, t.spectrum_b, t.init, t.refine) > 0
    assert t.total >= t.read + t.spectrum_a + t.spectrum_b + t.init + t.refine + t.unflip
    # the contest: the two best candidates refined a -> b (the best-scored one scores
    # alike), then the best of them turned about a's longest axis (a poor map on this
    # blob, which has no such near-symmetry); the winner is the Ranking's
    from sfop.ranking import Ranking

    assert [(h.direction, h.turned) for h in res.hypotheses] == [("a->b", False)] * 2 + [("a->b", True)]
    assert not res.winner.turned and res.hypotheses[2].quality.value > res.winner.quality.value + 0.1
    A, B = sfop.prepare(example_paths[0]), sfop.prepare(example_paths[1])
    best = Ranking(res.hypotheses, A.spectrum, B.spectrum).winner
    assert res.hypotheses[res.chosen] is best
    assert np.array_equal(best.p2p, res.p2p) and best.C0 is res.fmap_init


def test_p2p_init_restarts_the_winning_refinement(example_paths):
    # the start map of the winning hypothesis, given back as p2p_init with the same
    # schedule, reruns exactly that refinement: the same map
    A, B = sfop.prepare(example_paths[0]), sfop.prepare(example_paths[1])
    res = sfop.match(A, B, init={"directions": "both"})
    assert res.p2p_init.shape == res.p2p.shape and res.p2p_init.dtype == np.int64
    again = sfop.match(A, B, p2p_init=res.p2p_init)
    assert np.array_equal(again.p2p, res.p2p)
    assert np.array_equal(again.p2p_init, res.p2p_init)
    # on samples there is no dense start to report
    assert sfop.match(A, B, "meyer", samples=800).p2p_init is None


def test_sampled_refinement_close_to_dense(example_paths, example_error):
    A, B = sfop.prepare(example_paths[0]), sfop.prepare(example_paths[1])
    dense = example_error(sfop.match(A, B, "meyer", samples=0).p2p)
    res = sfop.match(A, B, "meyer", samples=800)
    assert res.p2p.shape == (2562,)  # always a dense map
    sampled = example_error(res.p2p)
    assert sampled < 1.2 * dense and sampled < 0.05
    # the dense map at the end is searched near the samples' matches: the same as a
    # search over all of b for (almost) every vertex
    full = pointmap_from_fmap(res.fmap, A.spectrum.evecs, B.spectrum.evecs)
    assert (full == res.p2p).mean() > 0.99


def test_guided_pointmap_is_exact_for_an_isometric_copy(mesh_a):
    from sfop.pointmap import guided_pointmap
    from sfop.sampling import farthest_point_sampling

    spec = spectrum(*mesh_a, k=40)
    perm = np.random.default_rng(3).permutation(spec.n_vertices)
    inv = np.argsort(perm)
    shuffled = Spectrum(
        vertices=spec.vertices[perm],
        faces=inv[spec.faces],
        evals=spec.evals,
        evecs=spec.evecs[perm],
        mass=spec.mass[perm],
        scale=spec.scale,
    )
    ia = farthest_point_sampling(spec.vertices, 300)
    ib = farthest_point_sampling(shuffled.vertices, 300)
    p2p_s = ib[pointmap_from_fmap(np.eye(40), spec.evecs[ia], shuffled.evecs[ib])]
    got = guided_pointmap(np.eye(40), spec, shuffled, (ia, ib), p2p_s)
    np.testing.assert_array_equal(got, inv)


def test_bidirectional_stage_keeps_identity(mesh_a):
    spec = spectrum(*mesh_a, k=30)
    sched = sfop.get_schedule({"stages": [{"family": "zoomout", "sizes": [20, 30], "bidirectional": True}]})
    p2p, C = refine(np.arange(spec.n_vertices), spec, spec, sched)
    np.testing.assert_array_equal(p2p, np.arange(spec.n_vertices))
    np.testing.assert_allclose(C, np.eye(30), atol=1e-8)


@pytest.mark.parametrize("scale", [1e-3, 1e3])
def test_scale_and_translation_do_not_change_the_map(example_paths, scale):
    Va, Fa = sfop.read_mesh(example_paths[0])
    Vb, Fb = sfop.read_mesh(example_paths[1])
    ref = sfop.match((Va, Fa), (Vb, Fb), "meyer").p2p
    moved = sfop.match((Va * scale + 7.0, Fa), (Vb * scale - 3.0, Fb), "meyer").p2p
    assert (moved != ref).mean() < 0.001


def test_invert_map_recovers_the_inverse_of_an_isometry(mesh_a):
    V, F = mesh_a
    perm = np.random.default_rng(7).permutation(len(V))
    inv = np.argsort(perm)
    A, B = sfop.prepare((V, F), k=60), sfop.prepare((V[perm], inv[F]), k=60)
    # q: b -> a, the true map (new vertex j is old vertex perm[j]); its inverse is inv
    p = invert_map(perm, A.spectrum, B.spectrum)
    assert p.shape == (len(V),) and (p == inv).mean() > 0.95
    # on samples: only the sampled vertices of a, among the samples of b
    ia = np.arange(0, len(V), 3)
    ib = inv[ia]  # the images of a's samples are b's samples
    ps = invert_map(perm, A.spectrum, B.spectrum, pairs=(ia, ib))
    assert ps.shape == ia.shape and (ps == inv[ia]).mean() > 0.95


@pytest.fixture
def torn(mesh_a):
    """A shuffled copy and a map that sends the top of a to the bottom of b and back."""
    V, F = mesh_a
    perm = np.random.default_rng(8).permutation(len(V))
    inv = np.argsort(perm)
    A, B = sfop.prepare((V, F), k=60), sfop.prepare((V[perm], inv[F]), k=60)
    z = V[:, 2]
    top, bottom = np.flatnonzero(z > np.quantile(z, 0.8)), np.flatnonzero(z < np.quantile(z, 0.2))
    bad = inv.copy()
    bad[top] = inv[bottom[np.random.default_rng(9).integers(0, len(bottom), len(top))]]
    return A, B, inv, perm, bad


@pytest.mark.parametrize("directions", ["both", "auto", "forward"])
def test_the_smoother_direction_wins(torn, monkeypatch, directions):
    from sfop import settle, starts
    from sfop.ranking import ContestSettings
    from sfop.score import map_score

    A, B, truth, truth_ba, bad = torn
    q_bad, q_truth = map_score(A.spectrum, B.spectrum, bad), map_score(A.spectrum, B.spectrum, truth)
    limits = ContestSettings()
    assert q_bad.dirichlet > limits.suspect_dirichlet or q_bad.coverage > limits.suspect_coverage
    assert q_truth.dirichlet < limits.suspect_dirichlet and q_truth.coverage < limits.suspect_coverage
    calls = []

    def fake_refine(X, Y, p2p, run, res=None, flips=True, **kw):
        # the refinement of the a -> b hypothesis "lands" on the torn map; the b -> a
        # hypothesis (turned into a start a -> b) is returned as it starts
        assert X is A and Y is B
        calls.append(len(calls))
        q = bad if len(calls) == 1 else p2p
        return q, fmap_from_pointmap(q, X.spectrum.evecs, X.spectrum.mass, Y.spectrum.evecs)

    monkeypatch.setattr(settle, "refine_map", fake_refine)
    ranks = []
    real_rank = starts.rank_initial_maps
    monkeypatch.setattr(
        starts,
        "rank_initial_maps",
        lambda X, Y, *a, **k: ranks.append("a" if X is A else "b") or real_rank(X, Y, *a, **k),
    )
    # no part recombination either: only the directions' own hypotheses
    init = {"directions": directions, "refined": 1, "turned": False, "recombine": False}
    res = sfop.match(A, B, init=init)
    if directions == "forward":
        assert ranks == ["a"] and calls == [0] and np.array_equal(res.p2p, bad)
    else:
        assert ranks == ["a", "b"] and calls == [0, 1]
        assert (res.p2p == truth).mean() > 0.95
        assert (res.p2p_init == truth).mean() > 0.95  # the start of the b -> a hypothesis


def test_part_recombination_mends_a_winner_torn_on_a_part(torn, monkeypatch):
    # the only hypothesis lands on the map torn at the top of a; the candidates are right
    # there, and the winner with a candidate's map on that part is the composite that wins
    from sfop import settle

    A, B, truth, _, bad = torn
    calls = []

    def fake_refine(X, Y, p2p, run, res=None, flips=True, **kw):
        calls.append(len(calls))
        q = bad if len(calls) == 1 else p2p  # the composite is returned as it starts
        return q, fmap_from_pointmap(q, X.spectrum.evecs, X.spectrum.mass, Y.spectrum.evecs)

    monkeypatch.setattr(settle, "refine_map", fake_refine)
    init = {"directions": "forward", "refined": 1, "turned": False, "scored": False}
    res = sfop.match(A, B, init=init)
    assert calls == [0, 1] and len(res.hypotheses) == 2 and res.chosen == 1
    top = A.spectrum.vertices[:, 2] > np.quantile(A.spectrum.vertices[:, 2], 0.8)
    assert (res.p2p[top] == truth[top]).mean() > 0.9 and np.array_equal(res.p2p[~top], bad[~top])
    share = A.spectrum.mass[top].sum() / A.spectrum.mass.sum()
    assert res.winner.parts == pytest.approx(share, abs=0.05)
    assert [h["parts"] > 0 for h in res.report()["hypotheses"]] == [False, True]
    assert res.winner.quality.value < res.hypotheses[0].quality.value - 0.1
    calls.clear()
    off = sfop.match(A, B, init=dict(init, recombine=False))
    assert calls == [0] and np.array_equal(off.p2p, bad) and len(off.hypotheses) == 1


@pytest.mark.slow
def test_faust_reverse_direction_rescues_a_torn_map(faust_shape):
    """tr_reg_085 -> tr_reg_094: both best a -> b hypotheses swap a part;
    the b -> a search finds the right map, and its score tells which to keep
    (geodesic error 15.5 against 1.5; the Euclidean proxy here reads about 7.8 and 1.4)."""

    Va, Fa, ga = faust_shape("tr_reg_085")
    Vb, Fb, gb = faust_shape("tr_reg_094")
    A, B = sfop.prepare((Va, Fa)), sfop.prepare((Vb, Fb))

    def err(p):
        return np.linalg.norm(Vb[p[ga]] - Vb[gb], axis=1).mean() / np.sqrt(0.6)

    assert err(sfop.match(A, B, init={"directions": "forward"}).p2p) > 0.06  # torn (Euclidean x100 > 6)
    assert err(sfop.match(A, B).p2p) < 0.04


# the contest's two best-ranked hypotheses only (the best-scored one:
# test_the_contest_refines_the_best_scored_candidate; the turned probe: tests/test_turned.py)
NO_PROBE = {"turned": False, "scored": False}


def test_contest_on_samples_then_the_best_at_full_resolution(example_paths, example_error):
    # the hypotheses refined on 400 samples per shape, then again at full resolution,
    # best first, until one is not suspect: as accurate as the contest at full
    # resolution; the winner is one of those refined again and its map is returned;
    # its start, given back as p2p_init, reruns that refinement exactly
    from sfop.ranking import ContestSettings

    A, B = sfop.prepare(example_paths[0]), sfop.prepare(example_paths[1])
    full = sfop.match(A, B, contest_samples=0, init=NO_PROBE)
    never_merge = ContestSettings(same_share=-1.0)  # no candidate merged: two hypotheses
    cheap = sfop.match(A, B, contest_samples=400, contest=never_merge, init=NO_PROBE)
    assert [h.n_samples for h in full.hypotheses] == [0, 0] and not full.merged and not cheap.merged
    assert sorted(h.n_samples for h in cheap.hypotheses) == [0, 400]  # the best was not suspect
    e_full = example_error(full.p2p)
    e_cheap = example_error(cheap.p2p)
    assert e_cheap < max(1.2 * e_full, e_full + 0.005)
    best = cheap.winner
    assert best is cheap.hypotheses[cheap.chosen] and best.n_samples == 0
    assert np.array_equal(best.p2p, cheap.p2p) and best.start.shape == cheap.p2p.shape
    assert all(h.p2p.shape == (A.spectrum.n_vertices,) for h in cheap.hypotheses)
    report = cheap.report()["hypotheses"]
    assert [h["chosen"] for h in report].count(True) == 1 and {h["samples"] for h in report} == {0, 400}
    again = sfop.match(A, B, p2p_init=cheap.p2p_init, contest_samples=400, contest=never_merge, init=NO_PROBE)
    assert np.array_equal(again.p2p, cheap.p2p)


@pytest.mark.parametrize("rivals", [False, True])
def test_contest_on_samples_refines_again_while_the_best_is_suspect(example_paths, monkeypatch, rivals):
    # every map scored as torn: each hypothesis is refined again at full resolution,
    # coarse to fine (on the contest's samples below the largest size), then, the
    # best still torn, the winner and its rivals densely throughout (the example's two
    # candidates are one map, no rivals; with share -1 and a wide margin, rivals)
    from sfop import settle
    from sfop.ranking import ContestSettings

    A, B = sfop.prepare(example_paths[0]), sfop.prepare(example_paths[1])
    torn_and_apart = ContestSettings(suspect_dirichlet=0.0, same_share=-1.0)  # no candidate merged
    if rivals:
        torn_and_apart = dataclasses.replace(torn_and_apart, share=-1.0, margin=1.0, descriptor_margin=10.0)
    calls, real = [], settle.refine

    def spy(*args, pairs=None, coarse=None, resume=None, stop_after=None, **kw):
        kind = "sampled" if pairs is not None else "coarse" if coarse is not None else "dense"
        calls.append(kind + (" resumed" if resume is not None else "") + (" stage 1" if stop_after else ""))
        return real(*args, pairs=pairs, coarse=coarse, resume=resume, stop_after=stop_after, **kw)

    monkeypatch.setattr(settle, "refine", spy)  # every refinement of the run (settle.Run.refine)
    res = sfop.match(A, B, contest_samples=400, directions="forward", contest=torn_and_apart, init=NO_PROBE)
    # each candidate's first stage, then the rest of its contest refinement from there;
    # coarse to fine goes on from the contest's refinement on the same samples
    warm = ["sampled stage 1", "sampled resumed"]
    dense = ["dense", "dense"] if rivals else ["dense"]
    assert calls == warm + warm + ["coarse resumed", "coarse resumed"] + dense
    assert [h.n_samples for h in res.hypotheses] == [0, 0]
    assert any("torn or folded" in u for u in res.unsure)


def test_refined_throughout_only_replaces_a_worse_scored_refinement(make_hypothesis, monkeypatch):
    # the second pass (throughout, after coarse to fine left the best torn) keeps each
    # hypothesis's better scored refinement: 0's new one is worse, 1's better
    import types

    from sfop import settle
    from sfop.ranking import ContestSettings

    old = [make_hypothesis(np.array([i]), d, 0.02) for i, d in enumerate((1.30, 1.35))]
    new = {0: make_hypothesis(np.array([0]), 1.40, 0.02), 1: make_hypothesis(np.array([1]), 1.05, 0.02)}
    monkeypatch.setattr(settle, "hypothesis", lambda sa, sb, start, *a, **kw: new[int(start[0])])
    # one vertex on a, mapped by the two to vertices of b a unit apart: two different maps
    spectrum = types.SimpleNamespace(mass=np.ones(1), vertices=np.array([[0.0, 0, 0], [1.0, 0, 0]]))
    shape = types.SimpleNamespace(spectrum=spectrum)
    run = types.SimpleNamespace(coarse=None, settings=ContestSettings())

    def second_pass(better):
        out, done = list(old), [0, 1]
        best = settle._refine_again(shape, shape, out, done, [0, 1], 0, run, None, None, better=better)
        return out, best

    out, best = second_pass(better=True)
    assert out[0] is old[0] and out[1] is new[1] and best is new[1]
    out, best = second_pass(better=False)  # the first pass replaces whatever it refines again
    assert out[0] is new[0] and out[1] is new[1]


def test_contest_candidates_that_become_one_map_are_refined_once(example_paths, example_error):
    # the example pair's two candidates are the same map after the schedule's first stage
    # on the contest's samples: only the first goes on; the other is reported as merged.
    # The first's first stage is the one it had with both refined, and the map is as
    # accurate as with both
    from scipy.spatial import cKDTree

    from sfop.ranking import ContestSettings, Merged

    limits = ContestSettings()
    A, B = sfop.prepare(example_paths[0]), sfop.prepare(example_paths[1])
    Va, Vb = A.spectrum.vertices, B.spectrum.vertices
    one = sfop.match(A, B, contest_samples=400, directions="forward", init=NO_PROBE)
    never_merge = ContestSettings(same_share=-1.0)
    both = sfop.match(A, B, contest_samples=400, directions="forward", contest=never_merge, init=NO_PROBE)
    assert len(both.hypotheses) == 2 and not both.merged
    h0, h1 = both.hypotheses
    assert len(one.hypotheses) == 1
    assert one.merged == [Merged(h1.direction, h1.k0, h1.orientation, 0)]
    assert one.report()["merged"] == [
        {
            "direction": h1.direction,
            "k0": h1.k0,
            "orientation": h1.orientation,
            "same_as": 0,
            "turned": False,
            "source": "descriptors",
        }
    ]
    # what made them one map: apart on at most SAME_SHARE of a's area after the first stage
    ia = h0.warm.pairs[0]
    area = np.bincount(cKDTree(Va[ia]).query(Va)[1], weights=A.spectrum.mass, minlength=len(ia))
    apart = np.linalg.norm(Vb[h0.warm.cur] - Vb[h1.warm.cur], axis=1) > limits.apart
    assert area[apart].sum() <= limits.same_share
    assert h0.warm.step == len(sfop.get_schedule("default").stages[0].sizes)
    assert np.array_equal(one.hypotheses[0].warm.cur, h0.warm.cur)
    e_one, e_both = (example_error(r.p2p) for r in (one, both))
    assert e_one < max(1.1 * e_both, e_both + 0.003)
    # a contest at the run's resolution merges nothing
    assert not sfop.match(A, B, contest_samples=0, directions="forward").merged


def test_contest_and_refinement_both_on_samples(example_paths, example_error):
    # refinement on 1,200 samples, the contest and the coarse steps on 400 of them: a
    # dense map, as accurate as the refinement on samples with the contest at its resolution
    A, B = sfop.prepare(example_paths[0]), sfop.prepare(example_paths[1])
    plain = example_error(sfop.match(A, B, samples=1200, contest_samples=0).p2p)
    res = sfop.match(A, B, samples=1200, contest_samples=400)
    assert res.p2p.shape == (A.spectrum.n_vertices,)
    assert example_error(res.p2p) < max(1.2 * plain, plain + 0.005)


_ZOOMOUT_10_60 = sfop.get_schedule(
    {"stages": [{"family": "zoomout", "sizes": {"start": 10, "stop": 60, "step": 10}}]}
)


def _shuffled_copy(mesh, perm_seed, start_seed):
    """(A, B, perm, inv, start): the mesh and its copy with vertices shuffled by ``perm``
    (prepared, k = 60), ``inv`` the true map A -> B, and ``start`` that map with each
    vertex moved to one of its 8 nearest neighbours."""
    from scipy.spatial import cKDTree

    V, F = mesh
    perm = np.random.default_rng(perm_seed).permutation(len(V))
    inv = np.argsort(perm)
    A, B = sfop.prepare((V, F), k=60), sfop.prepare((V[perm], inv[F]), k=60)
    near = cKDTree(V).query(V, k=8)[1]
    start = inv[near[np.arange(len(V)), np.random.default_rng(start_seed).integers(0, 8, len(V))]]
    return A, B, perm, inv, start


def test_coarse_to_fine_refinement(example_paths, mesh_a, example_error):
    # the steps below the largest size on samples, the last ones dense: an isometric
    # copy with shuffled vertices is matched back exactly, and on the example pair the
    # map is as accurate as the dense refinement's
    from sfop.sampling import farthest_point_sampling

    V, _ = mesh_a
    A, B, perm, inv, start = _shuffled_copy(mesh_a, 5, 6)
    sched = _ZOOMOUT_10_60
    coarse = (farthest_point_sampling(V, 300), farthest_point_sampling(V[perm], 300))
    assert (start == inv).mean() < 0.2
    p2p, C = refine(start, A.spectrum, B.spectrum, sched, coarse=coarse)
    np.testing.assert_array_equal(p2p, inv)
    assert C.shape == (60, 60)
    A, B = sfop.prepare(example_paths[0]), sfop.prepare(example_paths[1])
    start = sfop.match(A, B, contest_samples=0).p2p_init
    sched = sfop.get_schedule("default")
    dense = example_error(refine(start, A.spectrum, B.spectrum, sched)[0])
    cf = refine(start, A.spectrum, B.spectrum, sched, coarse=(A.fps(400), B.fps(400)))[0]
    assert example_error(cf) < max(1.2 * dense, dense + 0.005)


def test_coarse_to_finer_samples_by_an_exact_search_among_them(mesh_a, monkeypatch):
    # coarse samples, then finer samples, then every vertex: the map passes to the
    # finer samples by the last coarse C's nearest neighbours among them (no dense map);
    # the guided search runs once, for the dense map at the end. An isometric copy with
    # shuffled vertices is matched back exactly.
    from sfop import refine as rf
    from sfop.sampling import farthest_point_sampling

    V, _ = mesh_a
    A, B, perm, inv, start = _shuffled_copy(mesh_a, 7, 8)
    sched = _ZOOMOUT_10_60
    fine = (farthest_point_sampling(V, 1200), farthest_point_sampling(V[perm], 1200))
    coarse = (fine[0][:300], fine[1][:300])
    guided, searched = rf.guided_pointmap, []
    monkeypatch.setattr(rf, "guided_pointmap", lambda *a: searched.append(len(a[3][0])) or guided(*a))
    p2p, C = refine(start, A.spectrum, B.spectrum, sched, pairs=fine, coarse=coarse)
    assert searched == [1200]
    np.testing.assert_array_equal(p2p, inv)
    # on the fine samples alone, the map of the samples: only samples of b
    on_fine, _ = refine(start, A.spectrum, B.spectrum, sched, pairs=fine, coarse=coarse, dense=False)
    assert searched == [1200] and np.isin(on_fine, fine[1]).all()
    np.testing.assert_array_equal(on_fine, inv[fine[0]])


@pytest.fixture(scope="module")
def example_start(example_paths):
    """(A, B, start, schedule): the example pair prepared, the start map of its contest
    at full resolution and the default schedule, for the checkpoint tests."""
    A, B = sfop.prepare(example_paths[0]), sfop.prepare(example_paths[1])
    start = sfop.match(A, B, contest_samples=0, unflip=False).p2p_init
    return A, B, start, sfop.get_schedule("default")


def test_refinement_stopped_after_a_stage_goes_on_exactly(example_start):
    # stop_after=1: the first stage only, its state kept; resumed on the same samples, the
    # rest of the schedule gives bitwise the map of the whole refinement
    from sfop.refine import Checkpoint

    A, B, start, sched = example_start
    samples = (A.fps(400), B.fps(400))
    ck = Checkpoint()
    first, C1 = refine(start, A.spectrum, B.spectrum, sched, pairs=samples, checkpoint=ck, stop_after=1)
    n1 = len(sched.stages[0].sizes) * sched.stages[0].iterations
    assert ck.step == n1 and np.array_equal(ck.cur, first) and first.shape == (400,) and ck.C is C1
    assert C1.shape == (max(sched.stages[0].sizes),) * 2 and np.isin(first, samples[1]).all()
    alone = refine(
        start,
        A.spectrum,
        B.spectrum,
        dataclasses.replace(sched, stages=sched.stages[:1]),
        pairs=samples,
        dense=False,
    )
    assert (alone[0] == first).mean() > 0.99  # the first stage alone (its own Gram matrix: round-off)
    whole = refine(start, A.spectrum, B.spectrum, sched, pairs=samples)
    resumed = refine(None, A.spectrum, B.spectrum, sched, pairs=samples, resume=ck)
    np.testing.assert_array_equal(resumed[0], whole[0])
    np.testing.assert_array_equal(resumed[1], whole[1])
    with pytest.raises(ValueError, match="other samples"):
        refine(None, A.spectrum, B.spectrum, sched, pairs=(A.fps(300), B.fps(300)), resume=ck)


def test_coarse_to_fine_resumes_from_a_checkpoint(example_start):
    # a refinement on the coarse samples checkpointed before its largest size, then
    # resumed coarse to fine, gives the map of coarse to fine from the same start
    from sfop.refine import Checkpoint

    A, B, start, sched = example_start
    coarse = (A.fps(400), B.fps(400))
    ck = Checkpoint()
    refine(start, A.spectrum, B.spectrum, sched, pairs=coarse, checkpoint=ck)
    top = min(sched.k_max, A.spectrum.k, B.spectrum.k)
    below = max(min(sz, top) for _, sz in sched.steps() if min(sz, top) < top)
    assert ck.cur.shape == (400,) and ck.C.shape == (below, below)
    assert np.isin(ck.cur, coarse[1]).all()
    whole = refine(start, A.spectrum, B.spectrum, sched, coarse=coarse)
    resumed = refine(None, A.spectrum, B.spectrum, sched, coarse=coarse, resume=ck)
    np.testing.assert_array_equal(resumed[0], whole[0])
    np.testing.assert_allclose(resumed[1], whole[1])
    with pytest.raises(ValueError, match="other samples"):
        refine(None, A.spectrum, B.spectrum, sched, coarse=(A.fps(300), B.fps(300)), resume=ck)


def test_contest_on_samples_matches_a_shuffled_copy_back(mesh_a):
    V, F = mesh_a
    perm = np.random.default_rng(3).permutation(len(V))
    inv = np.argsort(perm)
    res = sfop.match((V, F), (V[perm], inv[F]), contest_samples=300)
    assert (res.p2p == inv).mean() > 0.95


def test_contest_sample_counts():
    from sfop.constants import CONTEST_SAMPLES
    from sfop.options import contest_count as _contest_count

    n = CONTEST_SAMPLES
    assert _contest_count("auto", (5000, 5000)) == n  # 6x fewer vertex pairs
    assert _contest_count("auto", (int(1.2 * n), int(1.2 * n))) == 0  # not worth it
    assert _contest_count("auto", (n // 2, 20 * n)) == 0  # one shape below the samples
    assert _contest_count(300, (1000, 900)) == 300 and _contest_count(1000, (1000, 900)) == 0
    assert _contest_count(0, (5000, 5000)) == 0
    msg = "contest_samples must be 'auto' or a non-negative integer, got -1"
    with pytest.raises(sfop.InputError, match=msg):
        sfop.match(np.eye(3), np.eye(3), contest_samples=-1)


@pytest.mark.skipif(not sfop.parallel.can_fork(), reason="no fork start method here")
def test_candidates_shared_between_processes_are_those_of_one(example_start, monkeypatch):
    # the candidate initial maps dealt to two processes (as many as BLAS threads are
    # allowed, each then on one thread): the same candidates, bitwise, in the same ranking
    from sfop import init as init_mod
    from sfop import parallel

    A, B = example_start[:2]
    cands = init_mod.InitSettings().candidates
    dealt = []
    real = parallel.fork_map
    monkeypatch.setattr(parallel, "fork_map", lambda fn, xs, jobs: dealt.append(jobs) or real(fn, xs, jobs))
    ranked = {}
    for jobs in (1, 2):
        monkeypatch.setattr(parallel, "blas_threads", lambda jobs=jobs: jobs)
        ranked[jobs] = init_mod.rank_initial_maps(A, B, cands)
    assert dealt == [1, 2]
    # above the dense meshes' size, all in this process (a large process costs more to fork)
    monkeypatch.setattr(init_mod, "SAMPLE_THRESHOLD", A.spectrum.n_vertices - 1)
    dealt.clear()
    above = init_mod.rank_initial_maps(A, B, cands)
    assert dealt == [1]
    np.testing.assert_array_equal(above[0].C, ranked[2][0].C)
    for one, two in zip(ranked[1], ranked[2], strict=True):
        for field in ("k0", "orientation", "flipped", "defect", "score"):
            assert getattr(one, field) == getattr(two, field)
        np.testing.assert_array_equal(one.C0, two.C0)
        np.testing.assert_array_equal(one.C, two.C)


def test_a_candidates_score_is_that_of_its_samples_map(example_start):
    # recomputed from the candidate's functional map: its samples' map (searched among
    # b's samples), scored with each sample standing for the area nearest to it
    from sfop import init as init_mod
    from sfop.constants import PROBE_SAMPLES
    from sfop.sampling import sample_area
    from sfop.score import map_score

    A, B = example_start[:2]
    ranked = init_mod.rank_initial_maps(A, B, init_mod.InitSettings().candidates)
    ia, ib = A.fps(PROBE_SAMPLES), B.fps(PROBE_SAMPLES)
    area = sample_area(A.spectrum, ia)
    for c in ranked:
        p = init_mod.point_map(c.C, A, B, targets=(ia, ib))
        want = map_score(A.spectrum, B.spectrum, p, samples=ia, area=area)
        assert np.isclose(c.score.dirichlet, want.dirichlet) and np.isclose(c.score.coverage, want.coverage)
    # a self-map's candidates are ranked by their defect alone (no score)
    assert all(c.score is None for c in init_mod.rank_initial_maps(A, A, [(20, -1.0)], reversing=True))


def test_the_best_scored_candidate_is_refined_too():
    from sfop.init import Candidate, to_refine
    from sfop.score import MapScore

    def cand(k0, value, flipped=False, misses=0):
        return Candidate(k0, 1.0, flipped, 0.0, None, None, misses, MapScore(value, 0.0))

    # ranked by defect: 20, 30, 40, 50; the best-scored is 40 (50 is flipped, 30 misses a landmark)
    ranked = [cand(20, 1.3), cand(30, 1.0, misses=1), cand(40, 1.1), cand(50, 0.9, flipped=True)]
    assert [c.k0 for c in to_refine(ranked, 2)] == [20, 30, 40]
    assert [c.k0 for c in to_refine(ranked, 2, scored=False)] == [20, 30]
    assert [c.k0 for c in to_refine(ranked, 3)] == [20, 30, 40]  # already among them
    assert [c.k0 for c in to_refine(ranked, 1)] == [20, 40]
    assert [c.k0 for c in to_refine([cand(20, 1.0)], 2)] == [20]
    # alike in score (within the contest's margin) to one of them: not refined
    assert [c.k0 for c in to_refine(ranked, 1, margin=0.19)] == [20, 40]
    assert [c.k0 for c in to_refine(ranked, 1, margin=0.25)] == [20]
    assert [c.k0 for c in to_refine([cand(20, 1.3), cand(30, 1.28)], 1, margin=0.05)] == [20]


def test_the_contest_refines_the_best_scored_candidate(example_start, monkeypatch):
    # the candidates ranked so that the best-scored comes last: the contest refines the
    # best-ranked and it; with "scored": false, the best-ranked alone
    from sfop import starts
    from sfop.ranking import ContestSettings

    A, B = example_start[:2]
    real = starts.rank_initial_maps
    order = {}

    def last_best(X, Y, *a, **k):
        ranked = real(X, Y, *a, **k)
        best = min(ranked, key=lambda c: (c.misses, c.flipped, c.score.value))
        order["best"] = (best.k0, best.orientation)
        out = [c for c in ranked if c is not best] + [best]
        order["gap"] = out[0].score.value - best.score.value
        return out

    monkeypatch.setattr(starts, "rank_initial_maps", last_best)
    apart = ContestSettings(same_share=-1.0, margin=0.0)  # no candidate merged
    init = {"refined": 1, "directions": "forward", "turned": False}
    res = sfop.match(A, B, init=init, contest=apart, contest_samples=0)
    assert [(h.k0, h.orientation) for h in res.hypotheses][1:] == [order["best"]]
    assert res.hypotheses[1].quality.dirichlet < apart.scored_dirichlet
    one = sfop.match(A, B, init={**init, "scored": False}, contest=apart, contest_samples=0)
    assert len(one.hypotheses) == 1 and (one.hypotheses[0].k0, one.hypotheses[0].orientation) != order["best"]
    # above the near-isometric limit it leaves the contest
    strict = dataclasses.replace(apart, scored_dirichlet=res.hypotheses[1].quality.dirichlet - 1e-6)
    left = sfop.match(A, B, init=init, contest=strict, contest_samples=0)
    assert [(h.k0, h.orientation) for h in left.hypotheses] == [(h.k0, h.orientation) for h in one.hypotheses]
    # alike in score: a contest margin above the score gap leaves it out
    alike = dataclasses.replace(apart, margin=order["gap"] + 1e-9)
    assert order["gap"] > 0
    assert len(sfop.match(A, B, init=init, contest=alike, contest_samples=0).hypotheses) == 1
    # b -> a, the best-ranked candidate alone
    both = sfop.match(A, B, init={**init, "directions": "both"}, contest=apart, contest_samples=0)
    assert [h.direction for h in both.hypotheses] == ["a->b", "a->b", "b->a"]


def test_a_pass_refines_one_map_once(make_hypothesis, monkeypatch):
    # hypotheses 0 and 1 hold one map (apart nowhere), 2 another: a pass of refinement
    # refines 0 and 2 and leaves 1 as it was; with same_share -1 nothing is one map
    import types

    from sfop import settle
    from sfop.ranking import ContestSettings

    spectrum = types.SimpleNamespace(mass=np.ones(1), vertices=np.array([[0.0, 0, 0], [1.0, 0, 0]]))
    shape = types.SimpleNamespace(spectrum=spectrum)
    torn = [make_hypothesis(np.array([v]), d, 0.02) for v, d in ((0, 1.30), (0, 1.31), (1, 1.35))]
    refined = []

    def fake(sa, sb, start, run, *a, **kw):
        refined.append(next(i for i, h in enumerate(torn) if h.start is start))
        return make_hypothesis(start, 1.3, 0.02)

    monkeypatch.setattr(settle, "hypothesis", fake)
    for same_share, expected in ((ContestSettings().same_share, [0, 2]), (-1.0, [0, 1, 2])):
        run = types.SimpleNamespace(coarse=None, settings=ContestSettings(same_share=same_share))
        out, done, refined[:] = list(torn), [0, 1, 2], []
        settle._refine_again(shape, shape, out, done, [0, 1, 2], 0, run, None, None)
        assert refined == expected
        assert (out[1] is torn[1]) == (1 not in expected)
