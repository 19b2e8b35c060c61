"""Partial left/right flips: the orientation field finds them, correct_flips undoes them."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import sfop
from sfop.geometry import icosphere
from sfop.symmetry import (
    correct_flips,
    face_orientation,
    flip_region,
    map_stretch,
    orientation_field,
    symmetry_map,
)

# a blob symmetric under x -> -x (the icosphere's vertex set is), and nothing else
LOBES = [
    ((0.0, 0.0, 1.0), 0.8, 0.35),
    ((0.8, 0.3, -0.5), 0.6, 0.3),
    ((-0.8, 0.3, -0.5), 0.6, 0.3),
    ((0.0, -1.0, -0.2), 0.4, 0.3),
    ((0.5, -0.3, 0.8), 0.3, 0.3),
    ((-0.5, -0.3, 0.8), 0.3, 0.3),
]


def symmetric_blob(level=4):
    V, F = icosphere(level)
    r = np.ones(len(V))
    for d, h, w in LOBES:
        d = np.asarray(d) / np.linalg.norm(d)
        r += h * np.exp(-(1 - V @ d) / w**2 * 2)
    return V * r[:, None], F


def mirror_index(V):
    """Vertex i -> the vertex at the mirrored position (exact on the icosphere)."""
    from scipy.spatial import cKDTree

    W = V * np.array([-1.0, 1.0, 1.0])
    d, j = cKDTree(V).query(W)
    assert d.max() < 1e-9
    return j


@pytest.fixture(scope="module")
def pair():
    V, F = symmetric_blob()
    rng = np.random.default_rng(3)
    perm = rng.permutation(len(V))  # b = a with its vertices shuffled
    inv = np.argsort(perm)
    Vb, Fb = V[perm], inv[F]
    A, B = sfop.prepare((V, F), k=60), sfop.prepare((Vb, Fb), k=60)
    return A, B, inv, mirror_index(V), V


def test_identity_keeps_and_mirror_reverses_every_face(mesh_a):
    V, F = mesh_a[0], mesh_a[1]
    ident = np.arange(len(V))
    assert np.all(face_orientation(V, F, V, F, ident) == 1)
    # a mirror image, with its faces re-wound so that it is outward-oriented again:
    # the index map onto it reverses orientation everywhere
    Vm, Fm = V * np.array([-1.0, 1.0, 1.0]), F[:, ::-1]
    assert np.all(face_orientation(V, F, Vm, Fm, ident) == -1)
    # two corners on one vertex: no orientation
    p = ident.copy()
    p[F[0, 1]] = p[F[0, 0]]
    assert face_orientation(V, F, V, F, p)[0] == 0


def test_field_marks_the_mirrored_part(pair):
    A, B, truth, S, V = pair
    good = truth
    assert flip_region(orientation_field(A.spectrum, B.spectrum, good), A.spectrum.mass)[1] == 0.0
    part = V[:, 2] > 0.3  # the upper part mapped through the mirror
    bad = truth.copy()
    bad[part] = truth[S[part]]
    R, share = flip_region(orientation_field(A.spectrum, B.spectrum, bad), A.spectrum.mass)
    true_share = A.spectrum.mass[part].sum()
    assert abs(share - true_share) < 0.35 * true_share
    assert (R == part).mean() > 0.9
    # the seam where the mirrored part meets the rest lengthens the image edges
    sa, sb = A.spectrum, B.spectrum
    assert abs(map_stretch(sa, sb, good) - 1) < 0.1
    assert map_stretch(sa, sb, bad) > 1.1 * map_stretch(sa, sb, good)


def test_symmetry_map_is_the_mirror(pair):
    A, _, _, S, V = pair
    found = symmetry_map(A)
    assert np.linalg.norm(V[found] - V[S], axis=1).mean() < 0.05 * np.ptp(V[:, 0])
    assert A.symmetry is found  # memoised


def test_symmetry_map_of_a_large_shape_through_its_samples(pair, monkeypatch):
    # above SAMPLE_THRESHOLD: the samples' self map, each vertex taking its nearest
    # sample's image (no dense search); still the mirror up to the samples' spacing
    import dataclasses

    from sfop import symmetry as sym

    A, _, _, S, V = pair
    monkeypatch.setattr(sym, "SAMPLE_THRESHOLD", 0)
    monkeypatch.setattr(sym, "DEFAULT_SAMPLES", 500)
    monkeypatch.setattr(sym, "guided_pointmap", lambda *a: pytest.fail("dense search"))
    found = symmetry_map(dataclasses.replace(A, symmetry=None))
    s = A.fps(500)
    cell = cKDTree(V[s]).query(V)[1]
    assert np.array_equal(found, found[s][cell]) and np.isin(found, s).all()
    spacing = np.median(cKDTree(V[s]).query(V[s], k=2)[0][:, 1])
    assert np.linalg.norm(V[found] - V[S], axis=1).mean() < spacing


def _partial_flip(truth, S, V):
    """The true map with its top part (z > 0.3) sent to the mirror side, and the
    short ZoomOut schedule the flip tests refine with."""
    bad = truth.copy()
    part = V[:, 2] > 0.3
    bad[part] = truth[S[part]]
    sizes = {"start": 20, "stop": 60, "step": 10}
    return bad, sfop.get_schedule({"stages": [{"family": "zoomout", "sizes": sizes}]})


def test_correct_flips_undoes_a_partial_flip(pair):
    A, B, truth, S, V = pair
    bad, sched = _partial_flip(truth, S, V)
    Vb = B.spectrum.vertices

    def err(p):
        return np.linalg.norm(Vb[p] - Vb[truth], axis=1).mean()

    fix = correct_flips(A, B, bad, sched)
    assert fix.corrected_with in ("a", "b") and fix.C is not None
    assert fix.mirrored_share > 0.1 and fix.trials[-1].side == fix.corrected_with
    assert err(fix.p2p) < 0.1 * err(bad)
    # a consistent map is returned as it is, with no work
    same = correct_flips(A, B, truth, sched)
    assert same.p2p is truth and same.C is None and same.corrected_with == "none" and not same.trials


def test_flip_probes_score_the_samples_map(pair, monkeypatch):
    # the probes refine on PROBE_SAMPLES samples and are scored as the samples' map
    # (each vertex with its nearest sample's image): no dense search for them; the
    # candidates refined in full are then searched densely
    from sfop import symmetry as sym

    A, B, truth, S, V = pair
    bad, sched = _partial_flip(truth, S, V)
    monkeypatch.setattr(sym, "PROBE_SAMPLES", 300)
    calls, scored = [], []
    real_refine, real_score = sym.refine, sym.map_score

    def spy(*a, **kw):
        calls.append((kw.get("pairs"), kw.get("dense", True)))
        return real_refine(*a, **kw)

    monkeypatch.setattr(sym, "refine", spy)
    monkeypatch.setattr(sym, "map_score", lambda sa, sb, p: scored.append(p) or real_score(sa, sb, p))
    fix = correct_flips(A, B, bad, sched)
    probes = [c for c in calls if c[0] is not None]
    assert probes and all(len(s[0]) == 300 and not dense for s, dense in probes)
    assert len(calls) - len(probes) == sum(not t.stopped for t in fix.trials)
    few, Va = A.fps(300), A.spectrum.vertices
    cell = cKDTree(Va[few]).query(Va)[1]
    # scored: the input, the probe of the input, the first side's probe: the probes'
    # maps are constant on the samples' cells, the input's is not
    assert all(np.array_equal(p, p[few][cell]) for p in scored[1:3])
    assert not np.array_equal(scored[0], scored[0][few][cell])
    assert fix.corrected_with in ("a", "b")


def test_flip_trials_on_samples_search_densely_only_the_kept_one(pair, monkeypatch):
    # a refinement on samples: the candidates refined in full stay maps of the samples
    # (measured with every vertex taking its nearest sample's image), and only the
    # candidate kept is searched densely, once
    from sfop import symmetry as sym

    A, B, truth, S, V = pair
    bad, sched = _partial_flip(truth, S, V)
    samples = (A.fps(800), B.fps(800))
    refined, searched = [], []
    real_refine, real_guided = sym.refine, sym.guided_pointmap

    def spy(*a, **kw):
        if kw.get("pairs") is samples:
            refined.append(kw.get("dense", True))
        return real_refine(*a, **kw)

    monkeypatch.setattr(sym, "refine", spy)
    monkeypatch.setattr(sym, "guided_pointmap", lambda *a: searched.append(a) or real_guided(*a))
    fix = correct_flips(A, B, bad, sched, pairs=samples)
    full = [t for t in fix.trials if not t.stopped]
    assert full and refined == [False] * len(full)
    cell = cKDTree(V[samples[0]]).query(V)[1]
    assert all(np.array_equal(t.p2p, t.p2p[samples[0]][cell]) for t in full)
    assert fix.corrected_with in ("a", "b") and len(searched) == 1
    assert searched[0][0] is fix.C and searched[0][3] is samples
    Vb = B.spectrum.vertices
    err = [np.linalg.norm(Vb[p] - Vb[truth], axis=1).mean() for p in (fix.p2p, bad)]
    assert err[0] < 0.1 * err[1]


def _spy_refine(monkeypatch):
    """Record each refinement correct_flips runs: a list of (its start map, its keywords)."""
    from sfop import symmetry as sym

    calls, real_refine = [], sym.refine

    def spy(*a, **kw):
        calls.append((np.array(a[0]), kw))
        return real_refine(*a, **kw)

    monkeypatch.setattr(sym, "refine", spy)
    return calls


def _corrected_start(A, B, bad, side):
    """``bad`` with its mirrored region sent through the self-symmetry of ``side``'s shape."""
    R = flip_region(orientation_field(A.spectrum, B.spectrum, bad), A.spectrum.mass)[0]
    start = bad.copy()
    if side == "b":
        start[R] = symmetry_map(B)[bad[R]]
    else:
        start[R] = bad[symmetry_map(A)[R]]
    return start


def test_flip_trials_measured_on_fewer_samples_refine_only_the_kept_one_fully(pair, monkeypatch):
    # trial_pairs: every candidate refined in full runs the whole schedule on them
    # (dense=False) and is measured as their map; only the kept one is refined again at
    # the refinement's resolution, resuming from the trial's state when they are its
    # coarse part: the same map as the coarse-to-fine refinement of its start
    from sfop.refine import refine

    A, B, truth, S, V = pair
    bad, sched = _partial_flip(truth, S, V)
    trial = (A.fps(800), B.fps(800))
    calls = _spy_refine(monkeypatch)
    fix = correct_flips(A, B, bad, sched, coarse=trial, trial_pairs=trial)
    full = [t for t in fix.trials if not t.stopped]
    on_trial = [kw for _, kw in calls if kw.get("pairs") is trial]
    assert full and len(on_trial) == len(full) and not any(kw["dense"] for kw in on_trial)
    cell = cKDTree(V[trial[0]]).query(V)[1]
    assert all(np.array_equal(t.p2p, t.p2p[trial[0]][cell]) for t in full)
    assert fix.corrected_with in ("a", "b")
    kept = [kw for _, kw in calls if kw.get("pairs") is None and kw.get("coarse") is trial]
    assert len(kept) == 1 and kept[0]["resume"] is not None
    start = _corrected_start(A, B, bad, fix.corrected_with)
    direct = refine(start, A.spectrum, B.spectrum, sched, coarse=trial)
    assert np.array_equal(fix.p2p, direct[0]) and np.allclose(fix.C, direct[1])
    Vb = B.spectrum.vertices
    err = [np.linalg.norm(Vb[p] - Vb[truth], axis=1).mean() for p in (fix.p2p, bad)]
    assert err[0] < 0.1 * err[1]


def test_both_sides_kept_only_the_last_is_refined_at_the_resolution(pair, monkeypatch):
    # with no "clean enough" stop both sides' candidates are tried; when both pass, the
    # better one (a's, as mirrored as b's on this symmetric pair) is kept, and it alone is
    # refined at the refinement's resolution: the choice rests on the trials only
    from sfop import symmetry as sym
    from sfop.refine import refine

    A, B, truth, S, V = pair
    bad, sched = _partial_flip(truth, S, V)
    trial = (A.fps(800), B.fps(800))
    monkeypatch.setattr(sym, "FLIP_CLEAN", -1.0)  # never clean enough
    calls = _spy_refine(monkeypatch)
    fix = correct_flips(A, B, bad, sched, coarse=trial, trial_pairs=trial)
    assert [t.side for t in fix.trials] == ["b", "a"] and not any(t.stopped for t in fix.trials)
    assert all(t.mirrored_share <= 0.5 * fix.mirrored_share and t.removes_seam(fix.score) for t in fix.trials)
    assert fix.corrected_with == "a"
    kept = [(q, kw) for q, kw in calls if kw.get("pairs") is None]
    assert len(kept) == 1 and kept[0][1]["resume"] is not None
    start = _corrected_start(A, B, bad, "a")
    assert np.array_equal(kept[0][0], start)
    direct = refine(start, A.spectrum, B.spectrum, sched, coarse=trial)
    assert np.array_equal(fix.p2p, direct[0]) and np.allclose(fix.C, direct[1])


@pytest.mark.slow
def test_faust_partial_flip_is_undone(faust_shape):
    """tr_reg_089 -> tr_reg_094 (one leg raised): the refined map has its upper body
    left/right swapped; correct_flips finds the part and the corrected map is right.
    Part recombination is off: it mends this map too (its turned donors on a half)."""
    Va, Fa, ga = faust_shape("tr_reg_089")
    Vb, Fb, gb = faust_shape("tr_reg_094")
    A, B = sfop.prepare((Va, Fa)), sfop.prepare((Vb, Fb))

    def err(p):
        return np.linalg.norm(Vb[p[ga]] - Vb[gb], axis=1).mean() / np.sqrt(0.6)

    # the flip check alone: no other hypotheses, no part recombination
    one = {"directions": "forward", "refined": 1, "recombine": False}
    raw = sfop.match(A, B, unflip=False, init=one).p2p
    fixed = sfop.match(A, B, init=one).p2p
    assert err(raw) > 0.08  # the flip: Euclidean error above 8 (x100)
    assert err(fixed) < 0.04  # undone: below 4
    mended = sfop.match(A, B, unflip=False, init={**one, "recombine": True}).p2p
    assert err(mended) < 0.04  # part recombination alone mends it too
