"""Map scores without ground truth: a collapsed map loses, and the meshing does not count."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

import sfop
from sfop.geometry import edge_table
from sfop.sampling import farthest_point_sampling
from sfop.score import coverage_defect, dirichlet_ratio, map_score
from sfop.symmetry import map_stretch


def _midpoint_subdivision(V, F):
    """(V', F'): every triangle split in four at its edge midpoints; V' = [V; midpoints]."""
    edges, inv, _ = edge_table(F)
    mid = len(V) + inv.reshape(3, -1)  # midpoint vertex of edges (0,1), (1,2), (2,0) per face
    a, b, c = F.T
    ab, bc, ca = mid
    F2 = np.concatenate([np.stack(t, axis=1) for t in ((a, ab, ca), (ab, b, bc), (ca, bc, c), (ab, bc, ca))])
    return np.vstack([V, V[edges].mean(axis=1)]), F2, edges


@pytest.fixture(scope="module")
def pair(example_paths, example_gt):
    A, B = (sfop.prepare(p, k=120) for p in example_paths)
    return A, B, example_gt


def test_an_isometry_scores_one_and_zero(mesh_a):
    V, F = mesh_a
    A = sfop.prepare((V, F), k=120)
    B = sfop.prepare((V * 3.0 + 1.0, F), k=120)  # the same surface, scaled and moved
    s = map_score(A.spectrum, B.spectrum, np.arange(len(V)))
    assert abs(s.dirichlet - 1) < 1e-6 and s.coverage < 1e-6


def test_a_collapsed_map_loses_every_contest(pair):
    A, B, truth = pair
    sa, sb = A.spectrum, B.spectrum
    good = map_score(sa, sb, truth)
    Vb = sb.vertices
    collapsed = {"one vertex": np.zeros_like(truth)}
    for n in (3, 10, 50):  # each vertex sent to the nearest of n points of b
        keep = farthest_point_sampling(Vb, n)
        collapsed[f"{n} vertices"] = keep[cKDTree(Vb[keep]).query(Vb[truth])[1]]
    upper = np.flatnonzero(Vb[:, 2] > np.median(Vb[:, 2]))  # onto half of b
    collapsed["half of b"] = upper[cKDTree(Vb[upper]).query(Vb[truth])[1]]
    for name, p2p in collapsed.items():
        bad = map_score(sa, sb, p2p)
        assert bad.value > good.value + 0.2, name
    # the image-edge stretch, by contrast, prefers the map onto half of b to the truth
    assert map_stretch(sa, sb, collapsed["half of b"]) < map_stretch(sa, sb, truth)


def test_a_torn_map_scores_worse(pair):
    A, B, truth = pair
    sa, sb = A.spectrum, B.spectrum
    Va = sa.vertices
    part = Va[:, 0] > np.quantile(Va[:, 0], 0.8)  # a fifth of a, sent to the other side
    torn = truth.copy()
    torn[part] = truth[cKDTree(Va).query(Va[part] * [-1.0, 1.0, 1.0])[1]]
    assert dirichlet_ratio(sa, sb, torn) > 1.2 * dirichlet_ratio(sa, sb, truth)
    assert coverage_defect(sa, sb, torn) > coverage_defect(sa, sb, truth) + 0.1


def test_a_map_scores_the_same_on_a_coarse_and_a_fine_target(pair, example_paths):
    """One correct map of a (subdivided, 10K vertices) onto b meshed with 3,000 and with
    12,000 vertices: the scores agree within 2%; the image-edge stretch does not."""
    _, _, truth = pair
    Va, Fa = sfop.read_mesh(example_paths[0])
    Vb, Fb = sfop.read_mesh(example_paths[1])
    Va2, Fa2, ea = _midpoint_subdivision(Va, Fa)
    Vb2, Fb2, _ = _midpoint_subdivision(Vb, Fb)
    # where each vertex of the fine a lands on b: its ground truth, or the middle of its
    # edge's two ground-truth points
    target = np.vstack([Vb[truth], Vb[truth[ea]].mean(axis=1)])
    A2 = sfop.prepare((Va2, Fa2), k=120)
    coarse, fine = sfop.prepare((Vb, Fb), k=120), sfop.prepare((Vb2, Fb2), k=120)
    p_coarse = cKDTree(Vb).query(target)[1]
    p_fine = cKDTree(Vb2).query(target)[1]
    sc = map_score(A2.spectrum, coarse.spectrum, p_coarse)
    sf = map_score(A2.spectrum, fine.spectrum, p_fine)
    assert abs(sc.dirichlet / sf.dirichlet - 1) < 0.02
    assert abs(sc.coverage - sf.coverage) < 0.02
    st_c = map_stretch(A2.spectrum, coarse.spectrum, p_coarse)
    st_f = map_stretch(A2.spectrum, fine.spectrum, p_fine)
    assert abs(st_c / st_f - 1) > 0.1  # why the contest no longer ranks by it


def test_doubts_say_when_two_different_maps_score_alike(pair, make_hypothesis):
    from sfop.ranking import Ranking

    A, B, truth = pair
    sa, sb = A.spectrum, B.spectrum

    def doubts(hypotheses, sa, sb):
        return Ranking(hypotheses, sa, sb).doubts()

    Va = sa.vertices
    other = truth.copy()
    half = Va[:, 0] > 0
    other[half] = truth[cKDTree(Va).query(Va[half] * [-1.0, 1.0, 1.0])[1]]  # half of a elsewhere
    good = make_hypothesis(truth, 1.02, 0.02)
    assert doubts([good, make_hypothesis(truth.copy(), 1.021, 0.02)], sa, sb) == []  # the same map twice
    assert doubts([good, make_hypothesis(other, 1.5, 0.3)], sa, sb) == []  # clearly worse
    assert doubts([good, make_hypothesis(other, 1.02, 0.02, flipped=True)], sa, sb) == []
    (line,) = doubts([good, make_hypothesis(other, 1.025, 0.02, direction="b->a")], sa, sb)
    assert line.startswith("two different maps score alike: b->a k0=20: 1.045 against the winner's ")
    # a rival that moves the local descriptors much more than the winner is no doubt;
    # a turned probe scoring better than the winner is, when it also keeps the
    # descriptors better (a probe that moves them even a little more is not)
    keeps = make_hypothesis(truth, 1.02, 0.02, descriptor=0.02)
    moves = make_hypothesis(other, 1.025, 0.02, descriptor=0.05)
    assert doubts([keeps, moves], sa, sb) == []
    worse = Ranking([keeps, make_hypothesis(other, 1.0, 0.01, descriptor=0.021, turned=True)], sa, sb)
    assert worse.doubts() == [] and worse.gap() is None
    probe = make_hypothesis(other, 1.0, 0.01, descriptor=0.019, turned=True)
    r = Ranking([keeps, probe], sa, sb)
    assert r.winner is keeps and r.gap() == pytest.approx(-0.03)
    (line,) = r.doubts()
    assert line.startswith(
        "the map turned front to back (about the source's longest axis) scores as well: 1.010"
    )
    # the winner itself poor, or every map mirrored
    (line,) = doubts([make_hypothesis(truth, 2.0, 0.02)], sa, sb)
    assert line.startswith("the best map looks torn or folded: Dirichlet ratio 2.000")
    (line,) = doubts([make_hypothesis(truth, 1.0, 0.0, flipped=True)], sa, sb)
    assert line == "every hypothesis reverses orientation (a mirrored map?)"


def test_match_reports_its_hypotheses_as_json(example_paths, tmp_path):
    import json

    from click.testing import CliRunner

    from sfop_cli.main import main

    out = tmp_path / "map.txt"
    r = CliRunner().invoke(main, ["match", *example_paths, "-o", str(out), "-p", "fast", "--json"])
    assert r.exit_code == 0, r.output
    rep = json.loads(r.stdout)
    assert rep["output"] == str(out) and isinstance(rep["unsure"], list)
    assert sum(h["chosen"] for h in rep["hypotheses"]) == 1
    chosen = next(h for h in rep["hypotheses"] if h["chosen"])
    best = min(rep["hypotheses"], key=lambda h: (h["flipped"], h["dirichlet"] + h["coverage"]))
    value = chosen["dirichlet"] + chosen["coverage"]
    assert value == pytest.approx(best["dirichlet"] + best["coverage"], abs=1e-3)
    assert set(rep["timings"]) >= {"spectrum_a", "init", "refine", "total"}


def test_a_map_of_samples_scores_like_the_dense_map(pair):
    """Every vertex a sample, each standing for its own mass: the dense scores exactly;
    1,000 farthest-point samples standing for the area nearest to them: within 5%, and
    a torn map still scores worse."""
    from sfop.sampling import sample_area

    A, B, truth = pair
    sa, sb = A.spectrum, B.spectrum
    every = np.arange(sa.n_vertices)
    dense, same = map_score(sa, sb, truth), map_score(sa, sb, truth, samples=every, area=sa.mass)
    assert np.isclose(dense.dirichlet, same.dirichlet, rtol=1e-12)
    assert np.isclose(dense.coverage, same.coverage, rtol=1e-12)
    idx = farthest_point_sampling(sa.vertices, 1000)
    area = sample_area(sa, idx)
    assert np.isclose(area.sum(), sa.mass.sum()) and (area > 0).all()
    s = map_score(sa, sb, truth[idx], samples=idx, area=area)
    assert abs(s.dirichlet / dense.dirichlet - 1) < 0.05
    Va = sa.vertices
    part = Va[:, 0] > np.quantile(Va[:, 0], 0.8)
    torn = truth.copy()
    torn[part] = truth[cKDTree(Va).query(Va[part] * [-1.0, 1.0, 1.0])[1]]
    assert map_score(sa, sb, torn[idx], samples=idx, area=area).value > s.value + 0.1
