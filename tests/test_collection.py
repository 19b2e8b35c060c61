"""A collection of maps checks itself: sfop.collection and ``sfop batch --consistent``."""

import json
import os
import shutil

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial import cKDTree

import sfop
from sfop.collection import check_collection, checkable
from sfop.geometry import icosphere
from sfop.io import read_map, write_map, write_off
from sfop_cli.main import main

# a lobed, asymmetric blob (as examples/make_pair.py): no self-map of it is an isometry
LOBES = [
    ((0.0, 0.0, 1.0), 0.9, 0.35),
    ((0.9, 0.1, -0.4), 0.6, 0.30),
    ((-0.5, 0.8, -0.3), 0.45, 0.28),
    ((-0.3, -0.9, -0.2), 0.7, 0.25),
]
STRETCH = [(1.0, 1.0, 1.0), (1.05, 0.95, 1.0), (0.95, 1.0, 1.05), (1.0, 1.05, 0.95), (1.03, 1.0, 0.97)]


def blob(D, stretch):
    r = np.ones(len(D))
    for d, h, w in LOBES:
        d = np.asarray(d) / np.linalg.norm(d)
        r += h * np.exp(-(1 - D @ d) / (w * w))
    return D * r[:, None] * stretch


@pytest.fixture(scope="module")
def collection():
    """Five blobs, one sphere triangulation in five vertex orders; ``truth[i][j]``: the exact map i -> j."""
    D, F = icosphere(3)
    rng = np.random.default_rng(7)
    perms = [rng.permutation(len(D)) for _ in STRETCH]  # vertex v of shape i is D[perm[v]]
    meshes, where = [], []
    for perm, s in zip(perms, STRETCH, strict=True):
        inv = np.argsort(perm)
        meshes.append((blob(D[perm], s), inv[F]))
        where.append(inv)  # direction d -> vertex of the shape
    truth = [[where[j][perm_i] for j in range(len(perms))] for perm_i in perms]
    # a wrong self-map of shape 0: its directions turned by 90 degrees about the x axis
    R = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])
    turn = where[0][cKDTree(D).query(D[perms[0]] @ R.T)[1]]
    shapes = {str(i): sfop.prepare(m, k=60) for i, m in enumerate(meshes)}
    return shapes, truth, turn, meshes


def maps_of(truth, planted=()):
    """The maps i -> j (i < j), exact except the ``planted`` ones (given as (i, j, p2p))."""
    out = {(str(i), str(j)): truth[i][j] for i in range(len(truth)) for j in range(i + 1, len(truth))}
    for i, j, p in planted:
        out[(str(i), str(j))] = p
    return out


def mean_distance(V, p, q):
    return float(np.linalg.norm(V[p] - V[q], axis=1).mean() / np.linalg.norm(np.ptp(V, axis=0)))


def test_a_consistent_collection_is_left_alone(collection):
    shapes, truth, _, _ = collection
    res = check_collection(shapes, maps_of(truth))
    assert res.replaced == [] and res.undecided == []
    assert all(len(v.clusters) == 1 for v in res.verdicts.values())


def test_a_shape_wrong_in_all_but_one_map_is_found_and_corrected(collection):
    """Shape 0's maps to 1, 2, 3 are all turned the same way (so they agree with each
    other through the right maps between 1, 2, 3); its map to 4 is right. The turned
    cluster scores worse than the collection's other maps, so the right one is the
    single map 0 -> 4, and the three are re-derived: the first through shape 4, the
    others through 4 or a map replaced before them (a trusted leg once replaced)."""
    shapes, truth, turn, meshes = collection
    planted = [(0, j, truth[0][j][turn]) for j in (1, 2, 3)]
    res = check_collection(shapes, maps_of(truth, planted))
    v = res.verdicts["0"]
    assert [sorted(g) for g in v.clusters] == [["1", "2", "3"], ["4"]] and v.right == 1
    assert sorted(r.pair for r in res.replaced) == [("0", "1"), ("0", "2"), ("0", "3")]
    throughs = [r.through for r in res.replaced]
    assert throughs[0] == "4" and set(throughs) <= {"1", "2", "4"} and set(throughs) != {"4"}
    for r in res.replaced:
        j = int(r.pair[1])
        V = meshes[j][0]
        assert r.after < r.before
        assert mean_distance(V, r.p2p, truth[0][j]) < 0.02
        assert mean_distance(V, truth[0][j][turn], truth[0][j]) > 0.2


def test_a_collection_that_cannot_decide_says_so(collection):
    """Every map of shape 0 turned the same way: they agree with each other through the
    right maps (one cluster), nothing to re-derive from; but they all score worse than
    the collection's other maps, so shape 0 is reported undecided and nothing replaced."""
    shapes, truth, turn, _ = collection
    planted = [(0, j, truth[0][j][turn]) for j in (1, 2, 3, 4)]
    res = check_collection(shapes, maps_of(truth, planted))
    assert res.replaced == [] and res.undecided == ["0"]
    assert len(res.verdicts["0"].clusters) == 1 and res.verdicts["0"].right is None


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.fixture(scope="module")
def matched(tmp_path_factory, collection):
    """The five blobs written and matched by ``sfop batch --all-pairs`` (the maps right, so
    the collection check doubts none): (mesh paths, output folder)."""
    _, _, _, meshes = collection
    root = tmp_path_factory.mktemp("matched")
    paths = [write_off(root / f"s{i}.off", V, F) for i, (V, F) in enumerate(meshes)]
    out = root / "out"
    r = run("batch", "--all-pairs", *paths, "--out", out, "-k", 60)
    assert r.exit_code == 0, r.output
    assert "10 matched, 0 failed, 0 already done; summary in" in r.output and "doubted" not in r.output
    return paths, out


def planted_copy(tmp_path, matched, collection):
    """A copy of the matched output with the maps s0 -> s1, s2, s3 turned the same way."""
    _, truth, turn, _ = collection
    out = tmp_path / "out"
    shutil.copytree(matched[1], out)
    for j in (1, 2, 3):
        write_map(out / f"s0__s{j}.txt", truth[0][j][turn])
    return out


def summary(out):
    with open(out / "summary.jsonl") as fh:
        return [json.loads(ln) for ln in fh]


def test_batch_doubts_a_planted_map(tmp_path, matched, collection):
    """A plain ``sfop batch`` checks its collection: the planted maps are reported unsure
    (status ``doubted``) and left as they are; ``--no-collection-check`` does not check."""
    paths = matched[0]
    out = planted_copy(tmp_path, matched, collection)
    before = {f: (out / f).read_text() for f in os.listdir(out) if f.endswith(".txt")}
    r = run("batch", "--all-pairs", *paths, "--out", out, "-k", 60)
    assert r.exit_code == 0, r.output
    assert "0 matched, 0 failed, 10 already done, 3 doubted by the collection; summary in" in r.output
    doubted = [x for x in summary(out) if x["status"] == "doubted"]
    assert sorted(x["pair"] for x in doubted) == ["s0__s1", "s0__s2", "s0__s3"]
    assert all(x["shape"] == paths[0] for x in doubted)
    assert (
        f"sfop: unsure s0__s1: the collection disagrees: at {paths[0]} it agrees with 2 other map(s)"
        in r.stderr
    )
    assert "--consistent re-derives it through the maps that agree" in doubted[0]["unsure"][0]
    assert all(x["confidence"]["level"] == "low" and x["confidence"]["by"] == "collection" for x in doubted)
    assert {f: (out / f).read_text() for f in before} == before
    n = len(summary(out))
    r = run("batch", "--all-pairs", *paths, "--out", out, "-k", 60, "--no-collection-check")
    assert r.exit_code == 0, r.output
    assert "doubted" not in r.output and "unsure" not in r.stderr and len(summary(out)) == n


def test_batch_consistent_replaces_a_planted_map(tmp_path, matched, collection):
    """``sfop batch --all-pairs --consistent``: maps of shape 0 overwritten with turned
    ones are found, replaced and reported in the summary; the others are kept."""
    _, truth, _, meshes = collection
    paths = matched[0]
    out = planted_copy(tmp_path, matched, collection)
    kept = {f: (out / f).read_text() for f in os.listdir(out) if f.startswith("s1__")}
    r = run("batch", "--all-pairs", *paths, "--out", out, "-k", 60, "--consistent")
    assert r.exit_code == 0, r.output
    assert "0 matched, 0 failed, 10 already done, 3 replaced by --consistent; summary in" in r.output
    replaced = [x for x in summary(out) if x["status"] == "replaced"]
    assert sorted(x["pair"] for x in replaced) == ["s0__s1", "s0__s2", "s0__s3"]
    assert all(x["shape"] == paths[0] for x in replaced) and replaced[0]["through"] == paths[4]
    # the later ones through s4, or through a map of s0 replaced before them
    assert {x["through"] for x in replaced} <= {paths[1], paths[2], paths[4]}
    assert all(x["score_after"] < x["score_before"] for x in replaced)
    assert f"sfop: replaced s0__s1: at {paths[0]} it agrees with 2 other map(s), but their median" in r.stderr
    for j in (1, 2, 3):
        p = read_map(out / f"s0__s{j}.txt")
        assert mean_distance(meshes[j][0], p, truth[0][j]) < 0.02
    assert {f: (out / f).read_text() for f in kept} == kept


def test_what_a_collection_can_check():
    """A shape with three neighbours, two of them joined, can be checked; a template's
    maps (each scan one neighbour) and a chain cannot."""
    assert checkable([("t", "a"), ("t", "b"), ("t", "c"), ("a", "b")])
    assert not checkable([("t", "a"), ("t", "b"), ("t", "c"), ("t", "d")])
    assert not checkable([("a", "b"), ("b", "c"), ("c", "d"), ("d", "e")])
    assert not checkable([("a", "b"), ("b", "c"), ("a", "c")])  # two neighbours each


class Votes:
    """A stand-in for the collection's maps at one shape ``x``: which of its neighbours'
    maps agree (``groups``: each a set of neighbours agreeing with each other, none with
    another group's) and the score of each map."""

    def __init__(self, groups, scores, others):
        from sfop.collection import ConsistencySettings

        self.settings = ConsistencySettings()
        nb = sorted(y for g in groups for y in g)
        self.agree = {"x": {(y, z): any(y in g and z in g for g in groups) for y in nb for z in nb if y != z}}
        self.score = {("x", y): s for y, s in scores.items()} | others

    def value(self, a, b):
        return self.score[(a, b)] if (a, b) in self.score else self.score[(b, a)]


def test_the_better_scored_way_of_seeing_a_shape_wins_over_the_larger():
    """Shape x's maps turned front to back agree with each other as the right ones do: four
    turned maps (score 1.15, within what the collection's other maps score) against two
    right ones (1.09). The two win: their median is below the four's by more than the
    margin times sqrt(4 / 2); at 1.14 they do not, and a single map never does."""
    from sfop.collection import _verdict

    turned, right = {"y1", "y2", "y3", "y4"}, {"y5", "y6"}
    others = {(f"o{i}", f"p{i}"): 1.05 + 0.02 * i for i in range(11)}  # 1.05 ... 1.25

    def verdict(scores, groups=(turned, right)):
        v = _verdict("x", Votes(groups, scores, others), set())
        return [sorted(g) for g in v.clusters], v.right

    scores = dict.fromkeys(turned, 1.15) | dict.fromkeys(right, 1.09)
    assert verdict(scores) == ([["y1", "y2", "y3", "y4"], ["y5", "y6"]], 1)
    # the limit: 1.15 - 0.02 * sqrt(4 / 2) = 1.1217
    assert verdict(scores | dict.fromkeys(right, 1.12))[1] == 1
    assert verdict(scores | dict.fromkeys(right, 1.125))[1] == 0
    # one map alone is the pair's own score, not another way of seeing x
    single = dict.fromkeys(turned | {"y5"}, 1.15) | {"y6": 1.0}
    assert verdict(single, (turned | {"y5"}, {"y6"}))[1] == 0
