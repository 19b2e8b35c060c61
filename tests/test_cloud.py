"""Point clouds: reading, normals, the tangent fan soup, the spectrum, and a whole match."""

import logging
import os

import numpy as np
import pytest
from click.testing import CliRunner

import sfop
from sfop import cloud
from sfop.errors import MeshError
from sfop.geometry import face_normals_areas, icosphere
from sfop_cli.main import main


def _sphere(level=3):
    V, F = icosphere(level)
    return V / np.linalg.norm(V, axis=1, keepdims=True), F


def _write_ply_points(path, V, N=None):
    cols = ["x", "y", "z"] + (["nx", "ny", "nz"] if N is not None else [])
    data = V if N is None else np.hstack([V, N])
    with open(path, "w") as fh:
        fh.write("ply\nformat ascii 1.0\n")
        fh.write(f"element vertex {len(V)}\n")
        fh.writelines(f"property float {c}\n" for c in cols)
        fh.write("end_header\n")
        np.savetxt(fh, data, fmt="%.7f")


def test_ply_and_xyz_clouds_read_back_in_file_order(tmp_path):
    V, _ = _sphere(2)
    N = V.copy()
    _write_ply_points(tmp_path / "s.ply", V, N)
    np.savetxt(tmp_path / "s.xyz", np.hstack([V, N]))
    np.savetxt(tmp_path / "p.xyz", V)
    for name, normals in (("s.ply", True), ("s.xyz", True), ("p.xyz", False)):
        P, Q = sfop.read_point_cloud(tmp_path / name)
        np.testing.assert_allclose(P, V, atol=1e-6)
        assert (Q is not None) == normals
        if normals:
            np.testing.assert_allclose(Q, N, atol=1e-6)
    assert sfop.io.is_point_cloud(tmp_path / "s.ply")


@pytest.mark.parametrize(
    "text, message",
    [
        ("0 0 0\n1 0 0\n0 1 x\n0 0 1\n", "line 3: expected numbers"),
        ("0 0 0 1\n", "line 1: expected 3 or 6 numbers \\(x y z \\[nx ny nz\\]\\), got 4"),
        ("0 0 0\n1 0 0 0\n", "line 2: expected 3 numbers \\(x y z\\) like the first line, got 4"),
        ("0 0 0 0 0 1\n1 0 0\n", "line 2: expected 6 numbers"),
        ("0 0 0\n1 0 0\n0 1 0\n1 1 0\n", "not on one plane"),
        ("0 0 0 0 0 0\n1 0 0 0 0 1\n0 1 0 0 0 1\n0 0 1 0 0 1\n", "zero or non-finite normal at 1 points"),
        ("# nothing\n", "empty file"),
    ],
)
def test_bad_clouds_name_the_file_and_line(tmp_path, text, message):
    path = tmp_path / "bad.xyz"
    path.write_text(text)
    with pytest.raises(MeshError, match=message) as exc:
        sfop.read_point_cloud(path)
    assert str(exc.value).startswith(str(path))


def test_a_cloud_is_not_a_mesh(tmp_path):
    V, _ = _sphere(1)
    _write_ply_points(tmp_path / "s.ply", V)
    with pytest.raises(MeshError, match="no faces \\(a point cloud\\); this needs a triangle mesh"):
        sfop.read_mesh(tmp_path / "s.ply")


def test_estimated_normals_point_outwards_on_a_sphere():
    V, _ = _sphere(3)
    rng = np.random.default_rng(0)
    V = V[rng.permutation(len(V))]
    N = cloud.estimate_normals(V)
    np.testing.assert_allclose(np.linalg.norm(N, axis=1), 1.0, atol=1e-9)
    assert (np.einsum("ij,ij->i", N, V) > 0.95).all()


def test_estimated_normals_agree_on_a_thin_shape():
    # a flat ellipsoid: the two faces are close, so a sign must not jump between them
    V, _ = _sphere(4)
    V = V * [1.0, 1.0, 0.2]
    N = cloud.estimate_normals(V)
    G = V / np.array([1.0, 1.0, 0.2]) ** 2  # the ellipsoid's outward gradient
    assert (np.einsum("ij,ij->i", N, G) > 0).all()


def test_orientation_faces_outwards_whatever_the_extreme_point():
    # at a fingertip the least-variance direction is across the finger, not outwards:
    # give the sphere's point of largest x such a normal. The sign of the whole cloud
    # follows its flux, not that point (which used to decide it, half of the time wrongly)
    V, _ = _sphere(3)
    root = np.argmax(V[:, 0])
    idx = cloud.neighbours(V, 10)
    for seed in range(8):
        rng = np.random.default_rng(seed)
        N = V * rng.choice([-1.0, 1.0], (len(V), 1))
        N[root] = rng.choice([-1.0, 1.0]) * np.array([0.0, 0.6, 0.8])
        out = cloud._orient_along_tree(N, V, idx)
        others = np.arange(len(V)) != root
        assert (np.einsum("ij,ij->i", out, V)[others] > 0.99).all(), seed


def test_tangent_fans_follow_the_normals_and_cover_every_point():
    V, _ = _sphere(3)
    F = cloud.tangent_fans(V, V)
    normals, areas = face_normals_areas(V, F)
    centre = V[F].mean(axis=1)
    assert (np.einsum("ij,ij->i", normals, centre) > 0).all()  # counter-clockwise about +n
    assert (areas > 0).all()
    assert np.array_equal(np.unique(F[:, 0]), np.arange(len(V)))
    # a soup over the sphere that covers it a few times, not a tangle
    assert 1.5 < areas.sum() / (4 * np.pi) < 5


def test_local_triangles_are_the_delaunay_triangles_around_each_point():
    # random points of a plane: around every point away from the border, its local
    # triangles are exactly the planar Delaunay triangles that have it as a corner
    from scipy.spatial import Delaunay

    rng = np.random.default_rng(3)
    P = np.column_stack([rng.random((600, 2)), np.zeros(600)])
    N = np.tile([0.0, 0.0, 1.0], (600, 1))
    F = cloud.local_triangles(P, N, cloud.neighbours(P, 30))
    T = Delaunay(P[:, :2]).simplices
    inner = np.flatnonzero((np.abs(P[:, :2] - 0.5) < 0.35).all(axis=1))
    for i in inner:
        ours = {frozenset(t) for t in F[F[:, 0] == i]}
        theirs = {frozenset(t) for t in T[(T == i).any(axis=1)]}
        assert ours == theirs, i
    normals, areas = face_normals_areas(P, F)
    assert (normals[:, 2] > 0).all() and (areas > 0).all()  # counter-clockwise about +z


def test_touching_parts_of_a_cloud_stay_apart():
    # two unit spheres 0.02 apart (less than the spacing of their points): the sheet test
    # keeps them two components, as the two meshes are; the neighbours alone join them
    V, _ = _sphere(4)
    V = V / np.linalg.norm(V, axis=1, keepdims=True)
    P = np.vstack([V, V + [2.02, 0.0, 0.0]])
    N = np.vstack([V, V])
    idx = cloud.neighbours(P, 30)
    W, A = cloud.cloud_laplacian(P, N, idx=idx)
    cross = abs(W[: len(V), len(V) :]).sum()
    assert cross == 0
    assert abs(A.sum() - 8 * np.pi) < 0.05 * 8 * np.pi
    F = cloud.local_triangles(P, N, idx)  # every neighbour kept
    assert ((F < len(V)).any(axis=1) & (F >= len(V)).any(axis=1)).any()


def test_cloud_spectrum_matches_the_sphere():
    # unit-area sphere: r^2 = 1 / (4 pi), first non-zero eigenvalue 2 / r^2 = 8 pi, three times
    V, F = _sphere(4)
    spec = cloud.cloud_spectrum(V, None, k=10)
    assert abs(spec.mass.sum() - 1) < 1e-12
    np.testing.assert_allclose(spec.evecs.T @ (spec.mass[:, None] * spec.evecs), np.eye(10), atol=1e-8)
    assert spec.evals[0] < 1e-6
    np.testing.assert_allclose(spec.evals[1:4], 8 * np.pi, rtol=0.03)
    mesh = sfop.prepare((V, F), k=10).spectrum
    np.testing.assert_allclose(spec.evals[1:], mesh.evals[1:], rtol=0.05)


def test_a_cloud_with_other_normals_has_its_own_cache_entry(tmp_path):
    # the normals decide a cloud's Laplacian: the same points with normals tilted by 10
    # degrees (every component stays within (-1, 1), so integer-rounded normals would
    # agree) must not read the first cloud's entry
    V, _ = _sphere(3)
    t = np.radians(10.0)
    R = np.array([[np.cos(t), -np.sin(t), 0.0], [np.sin(t), np.cos(t), 0.0], [0.0, 0.0, 1.0]])
    tilted = np.where((np.abs(V) < 0.9).all(axis=1, keepdims=True), V @ R.T, V)
    for name, N in (("a.ply", V), ("b.ply", tilted)):
        _write_ply_points(tmp_path / name, V, N)
    d = str(tmp_path / "cache")
    first = sfop.prepare(str(tmp_path / "a.ply"), k=12, cache_dir=d)
    second = sfop.prepare(str(tmp_path / "b.ply"), k=12, cache_dir=d)
    assert len([f for f in os.listdir(d) if f.endswith(".npz")]) == 2
    fresh = sfop.prepare(str(tmp_path / "b.ply"), k=12)
    np.testing.assert_array_equal(second.spectrum.evals, fresh.spectrum.evals)
    assert first.cache_entry[1] != second.cache_entry[1]


def test_repeated_points_share_their_first_copy_map(mesh_a):
    V = mesh_a[0]
    P = np.vstack([V, V[:5]])
    shape = sfop.prepare((P, None), k=20)
    assert shape.n_input == len(P) and shape.spectrum.n_vertices == len(V)
    assert np.array_equal(shape.repair.nearest[len(V) :], shape.repair.nearest[:5])


def test_outlying_points_are_left_out_and_take_their_nearest_points_map(caplog, monkeypatch):
    V, _ = _sphere(4)
    rng = np.random.default_rng(4)
    d = rng.standard_normal((6, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    flyers = d * np.array([[1.25], [1.3], [1.4], [0.7], [0.75], [1.5]])  # 4-7 spacings off, in and out
    P = np.vstack([V[:300], flyers, V[300:]])
    assert not cloud.outlying_points(V).any()
    assert np.array_equal(np.flatnonzero(cloud.outlying_points(P)), 300 + np.arange(6))
    monkeypatch.setattr(logging.getLogger("sfop"), "propagate", True)
    caplog.set_level(logging.WARNING, logger="sfop")  # CLI tests may leave it at ERROR
    shape = sfop.prepare((P, None), k=10)
    assert shape.spectrum.n_vertices == len(V) and shape.n_input == len(P)
    nearest = np.argmin(np.linalg.norm(V[None] - flyers[:, None], axis=2), axis=1)
    np.testing.assert_array_equal(
        shape.repair.original[shape.repair.nearest[300:306]], np.where(nearest < 300, nearest, nearest + 6)
    )
    assert [
        r.getMessage().endswith(
            "6 outlying points (off the surface the others sample) take the map of the point nearest to them"
        )
        for r in caplog.records
    ].count(True) == 1
    clean = sfop.prepare((V, None), k=10).spectrum
    np.testing.assert_allclose(shape.spectrum.evals[1:], clean.evals[1:], rtol=1e-6)


@pytest.mark.slow
def test_a_shuffled_cloud_of_a_mesh_is_matched_back(mesh_a):
    """The cloud of a mesh's vertices (shuffled, moved, no normals) -> the mesh: the
    map finds the shuffle back up to a small geodesic error."""
    V, F = mesh_a
    rng = np.random.default_rng(1)
    perm = rng.permutation(len(V))
    R = np.linalg.qr(rng.standard_normal((3, 3)))[0]
    R *= np.sign(np.linalg.det(R))  # a rotation: a reflection would mirror the cloud
    P = (V[perm] @ R.T) * 3.0 + 1.0
    res = sfop.match((P, None), (V, F))
    assert res.p2p.shape == (len(V),)
    err = sfop.geodesic_error(res.p2p, V, F, np.arange(len(V)), perm).mean
    assert err < 0.02  # a mirrored or random map scores above 0.2


def test_cli_matches_a_cloud_and_refuses_a_bad_one(tmp_path, mesh_a, example_paths):
    V, F = mesh_a
    np.savetxt(tmp_path / "a.xyz", V[::4])
    (tmp_path / "bad.xyz").write_text("0 0 0\n1 0 0\n0 1 x\n")
    runner = CliRunner()
    out = tmp_path / "map.txt"
    r = runner.invoke(
        main, ["match", str(tmp_path / "a.xyz"), example_paths[1], "-o", str(out), "-p", "fast"]
    )
    assert r.exit_code == 0, r.output
    p2p = np.loadtxt(out, dtype=np.int64)
    assert (
        p2p.shape == (len(V[::4]),)
        and 0 <= p2p.min()
        and p2p.max() < len(sfop.read_mesh(example_paths[1])[0])
    )
    bad_out = tmp_path / "bad_map.txt"
    r = runner.invoke(main, ["match", str(tmp_path / "bad.xyz"), example_paths[1], "-o", str(bad_out)])
    assert r.exit_code == 1
    assert r.output.strip() == f"sfop: error: {tmp_path / 'bad.xyz'}, line 3: expected numbers, got '0 1 x'"
    assert not os.path.exists(bad_out)
    r = runner.invoke(main, ["check", str(tmp_path / "a.xyz")])
    assert r.exit_code == 0
    head = (
        "point cloud, {} points, no normals (estimated when matched), repeated points 0, outlying points {}"
    )
    assert head.format(641, 0) in r.output
    np.savetxt(tmp_path / "stray.xyz", np.vstack([V[::4], V[::4].mean(axis=0) + [0.0, 0.0, 3.0]]))
    r = runner.invoke(main, ["check", str(tmp_path / "stray.xyz")])
    assert r.exit_code == 0
    assert head.format(642, 1) in r.output
