"""Landmarks: reading and checking them, and what they change in a match."""

import json

import numpy as np
import pytest
from test_turned import half_turn_pair

import sfop
from sfop.errors import InputError
from sfop.geometry import icosphere
from sfop.landmarks import (
    Landmarks,
    check_landmarks,
    landmark_distances,
    landmark_misses,
    read_landmark_dir,
    read_landmarks,
)
from sfop.refine import refine
from sfop.symmetry import turn_map
from sfop_cli.main import main


def write(path, text):
    path.write_text(text)
    return path


def test_a_landmark_file_is_read_with_comments_and_one_based(tmp_path):
    f = write(tmp_path / "L.txt", "# source target\n3 7\n\n10 2  # the tip\n")
    lm = read_landmarks(f, 20, 20)
    assert lm.a.tolist() == [3, 10] and lm.b.tolist() == [7, 2]
    lm1 = read_landmarks(f, 20, 20, one_based=True)
    assert lm1.a.tolist() == [2, 9] and lm1.b.tolist() == [6, 1]


@pytest.mark.parametrize(
    "text, message",
    [
        ("0 1\n5 30\n", "L.txt, line 2: target vertex 30 out of range for a target of 20 vertices (0..19)"),
        ("0 1\n# x\n0 4\n", "L.txt, line 3: source vertex 0 is a landmark twice (also line 1)"),
        ("0 1\n2 1\n", "L.txt, line 2: target vertex 1 is a landmark twice (also line 1)"),
        ("4\n5\n", "L.txt, line 1: expected 'i j' (a source and a target vertex), got one column"),
        ("0 1\n2\n", "L.txt, line 2: expected 2 integer column(s), got 1"),
        ("0 1.5\n", "L.txt, line 1: expected integer vertex indices, got '0 1.5'"),
        ("# nothing\n", "L.txt: empty landmark file"),
    ],
)
def test_a_bad_landmark_file_is_refused_naming_file_and_line(tmp_path, text, message):
    f = write(tmp_path / "L.txt", text)
    with pytest.raises(InputError) as exc:
        read_landmarks(f, 20, 20)
    assert str(exc.value) == f"{tmp_path / 'L.txt'}" + message[len("L.txt") :]


def test_one_based_landmarks_holding_a_zero_are_refused(tmp_path):
    f = write(tmp_path / "L.txt", "1 1\n0 3\n")
    with pytest.raises(InputError, match=r"line 2: source vertex -1 out of range"):
        read_landmarks(f, 20, 20, one_based=True)


@pytest.mark.parametrize(
    "landmarks, message",
    [
        (([], []), "no landmarks"),
        (([1, 2], [3]), "of one length"),
        (([1.5], [3]), "must be integers"),
        (([1], [99]), "landmark 0: target vertex 99 out of range"),
        ("0 1", "expected a pair"),
    ],
)
def test_python_landmarks_are_checked(landmarks, message):
    with pytest.raises(InputError, match=message):
        check_landmarks(landmarks, 20, 20)


def test_landmarks_as_pairs_or_an_array_are_the_same():
    a = check_landmarks(([1, 2], [3, 4]), 10, 10)
    b = check_landmarks(np.array([[1, 3], [2, 4]]), 10, 10)
    assert np.array_equal(a.a, b.a) and np.array_equal(a.b, b.b)
    assert np.array_equal(a.swapped().a, [3, 4])


def test_a_landmark_folder_needs_files_of_one_length(tmp_path):
    write(tmp_path / "x.txt", "1\n2\n3\n")
    write(tmp_path / "y.txt", "4\n5\n")
    with pytest.raises(InputError, match=r"y.txt: 2 landmarks, but .*x.txt has 3"):
        read_landmark_dir(tmp_path, ["x", "y", "z"])
    got = read_landmark_dir(tmp_path, ["x", "z"])
    assert list(got) == ["x"] and got["x"].vertices.tolist() == [1, 2, 3]


def test_landmark_distances_follow_the_surface_and_have_unit_a_norm():
    V, F = icosphere(3)
    spec = sfop.prepare((V, F), k=20).spectrum
    D = landmark_distances(spec, np.array([5, 40]))
    assert D.shape == (len(V), 2)
    assert np.allclose(spec.mass @ D**2, 1.0)
    assert D[5, 0] == 0.0 and D[40, 1] == 0.0
    X = spec.vertices / np.linalg.norm(spec.vertices, axis=1, keepdims=True)
    for col, lm in enumerate((5, 40)):
        arc = np.arccos(np.clip(X @ X[lm], -1.0, 1.0))  # great-circle angle from the landmark
        assert np.corrcoef(arc, D[:, col])[0, 1] > 0.99
        assert arc[np.argmax(D[:, col])] > 0.95 * np.pi  # the farthest vertex is near the antipode


def test_landmark_distances_give_an_unreachable_part_the_largest_distance():
    V, F = icosphere(2)
    both = (np.vstack([V, V + [3.0, 0.0, 0.0]]), np.vstack([F, F + len(V)]))
    spec = sfop.prepare(both, k=20).spectrum
    D = landmark_distances(spec, np.array([0]))[:, 0]
    assert np.isfinite(D).all()
    assert np.allclose(D[len(V) :], D[: len(V)].max())


def test_a_refinement_keeps_the_landmark_rows(example_paths):
    A, B = (sfop.prepare(p, k=60) for p in example_paths)
    start = np.zeros(A.spectrum.n_vertices, dtype=np.int64)  # every vertex onto one
    lm = Landmarks(np.array([3, 500, 1200]), np.array([10, 20, 30]))
    schedule = sfop.get_schedule("zoomout")
    p2p, _ = refine(start, A.spectrum, B.spectrum, schedule, anchors=lm)
    assert p2p[lm.a].tolist() == [10, 20, 30]
    samples = (np.concatenate([A.fps(200), lm.a]), np.concatenate([B.fps(200), lm.b]))
    q, _ = refine(start, A.spectrum, B.spectrum, schedule, pairs=samples, dense=False, anchors=lm)
    assert q[-3:].tolist() == [10, 20, 30]  # the rows of the landmarks among the samples


def test_one_landmark_decides_a_pair_that_the_geometry_cannot():
    """Without landmarks the contest picks one of two isometries and is unsure; one
    landmark pair taken from the other one makes the match return that one, without doubt."""
    (Va, Fa), (Vb, Fb), inv = half_turn_pair()
    A, B = sfop.prepare((Va, Fa), k=60), sfop.prepare((Vb, Fb), k=60)
    R = turn_map(A.spectrum)
    right, turned = inv, inv[R]  # vertex i of A lies at vertex inv[i] of B

    def near(p2p, ref):  # mean distance on b between two maps
        return np.linalg.norm(Vb[p2p] - Vb[ref], axis=1).mean()

    res0 = sfop.match(A, B)
    assert res0.unsure
    chosen, other = (right, turned) if near(res0.p2p, right) < near(res0.p2p, turned) else (turned, right)
    assert near(res0.p2p, chosen) < 0.05
    i = int(np.argmax(Va[:, 0]))  # on a bump, far from the axis of the turn
    res = sfop.match(A, B, landmarks=([i], [other[i]]))
    assert near(res.p2p, other) < 0.05
    assert res.p2p[i] == other[i]
    assert not any("turned front to back" in line for line in res.unsure)
    assert res.winner.misses == 0
    assert "landmarks would decide it" in res0.unsure[-1]


def test_landmark_misses_read_the_functional_map(example_paths):
    A, B = (sfop.prepare(p, k=60) for p in example_paths)
    res = sfop.match(A, B)
    lm = Landmarks(np.array([0, 100, 1000]), res.p2p[[0, 100, 1000]])
    assert landmark_misses(A.spectrum, B.spectrum, res.fmap, lm, 0.1) == 0
    far = Landmarks(lm.a, res.p2p[[1000, 0, 100]])  # the partners rotated: all far apart
    assert landmark_misses(A.spectrum, B.spectrum, res.fmap, far, 0.1) == 3


def test_match_with_landmarks_from_the_command_line(tmp_path, example_paths, example_gt):
    from click.testing import CliRunner

    rows = [(i, example_gt[i]) for i in (0, 200, 400)]
    lm = write(tmp_path / "L.txt", "".join(f"{i} {j}\n" for i, j in rows))
    out = tmp_path / "map.txt"
    r = CliRunner().invoke(main, ["match", *example_paths, "-o", str(out), "--landmarks", str(lm), "--json"])
    assert r.exit_code == 0, r.output
    p2p = sfop.read_map(out)
    assert all(p2p[i] == j for i, j in rows)
    rep = json.loads(r.stdout)
    assert all(h["landmarks_missed"] == 0 for h in rep["hypotheses"] if h["chosen"])


def test_a_bad_landmark_file_fails_before_any_spectrum(tmp_path, example_paths, no_eigensolve):
    from click.testing import CliRunner

    lm = write(tmp_path / "L.txt", "0 1\n5 999999\n")
    out = tmp_path / "map.txt"
    r = CliRunner().invoke(main, ["match", *example_paths, "-o", str(out), "--landmarks", str(lm)])
    assert r.exit_code != 0
    want = "line 2: target vertex 999999 out of range for a target of 3000 vertices (0..2999)"
    assert r.stderr.strip().splitlines() == [f"sfop: error: {lm}, {want}"]
    assert not out.exists()


def batch_with_landmarks(tmp_path, example_paths, a_lines, b_lines):
    """``sfop batch`` of the example pair with a landmark folder of a.txt and b.txt:
    (the result, the one summary record, the output folder, the landmark folder)."""
    from click.testing import CliRunner

    d = tmp_path / "lm"
    d.mkdir()
    write(d / "a.txt", "".join(f"{i}\n" for i in a_lines))
    write(d / "b.txt", "".join(f"{j}\n" for j in b_lines))
    out = tmp_path / "maps"
    args = ["batch", "--template", example_paths[1], example_paths[0], "--out", str(out)]
    r = CliRunner().invoke(main, args + ["--landmarks-dir", str(d)])
    (rec,) = [json.loads(x) for x in (out / "summary.jsonl").read_text().splitlines()]
    return r, rec, out, d


def test_batch_reads_a_landmark_folder(tmp_path, example_paths, example_gt):
    rows = np.array([(i, example_gt[i]) for i in (0, 200, 400)])
    r, rec, out, _ = batch_with_landmarks(tmp_path, example_paths, rows[:, 0], rows[:, 1])
    assert r.exit_code == 0, r.output
    assert rec["landmarks"] == 3
    p2p = sfop.read_map(out / (rec["pair"] + ".txt"))
    assert all(p2p[i] == j for i, j in rows)


def test_batch_refuses_a_landmark_vertex_out_of_range_for_that_pair(tmp_path, example_paths):
    r, rec, _, d = batch_with_landmarks(tmp_path, example_paths, [0, 9999], [0, 1])
    assert r.exit_code == 1
    assert rec["status"] == "failed"
    want = "line 2: vertex 9999 out of range for a mesh of 2562 vertices (0..2561)"
    assert rec["error"] == f"{d / 'a.txt'}, {want}"
