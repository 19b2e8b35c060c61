import json
import os

import numpy as np
import pytest
import scipy.sparse as sp
from click.testing import CliRunner
from conftest import DATA
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from sfop.errors import InputError
from sfop.evaluate import Geodesics, geodesic_error
from sfop.geometry import icosphere
from sfop.spectrum import laplacian
from sfop_cli.main import main


@pytest.fixture(scope="module")
def ellipsoid():
    V, F = icosphere(4)
    return V * [1.0, 0.7, 1.6], F


def test_identity_map_has_zero_error(ellipsoid):
    V, F = ellipsoid
    idx = np.arange(len(V))
    ev = geodesic_error(idx, V, F, idx, idx)
    assert ev.mean == 0.0 and ev.summary()["share_under"]["0.01"] == 1.0


def test_pair_distances_with_and_without_memo_agree(ellipsoid):
    V, F = ellipsoid
    rng = np.random.default_rng(5)
    src, dst = rng.integers(0, len(V), 300), rng.integers(0, len(V), 300)
    dst[:20] = src[:20]  # pairs of one vertex: 0
    plain = Geodesics(V, F).pair_distances(src, dst)
    memo = Geodesics(V, F, memo=True)
    np.testing.assert_array_equal(memo.pair_distances(src, dst), plain)
    np.testing.assert_array_equal(memo.pair_distances(src[::-1], dst[::-1]), plain[::-1])  # from memory
    assert (plain[:20] == 0).all() and (plain[20:] > 0).all()
    np.testing.assert_allclose(plain[20:], Geodesics(V, F).distances(src[20:])[np.arange(280), dst[20:]])


def test_shift_to_known_vertex_gives_that_distance(ellipsoid):
    V, F = ellipsoid
    i = 17
    exact = _exact(V, F, [i])[0]
    j = int(np.argmin(np.abs(exact - 0.5)))  # a vertex about 0.5 away along the surface
    p2p = np.arange(len(V))
    p2p[i] = j
    ev = geodesic_error(p2p, V, F, np.array([i, 3]), np.array([i, 3]), normalize="none")
    assert ev.errors[0] == pytest.approx(exact[j], rel=0.1) and ev.errors[1] == 0.0
    area_norm = geodesic_error(p2p, V, F, np.array([i]), np.array([i]))
    assert area_norm.errors[0] == pytest.approx(ev.errors[0] / np.sqrt(Geodesics(V, F).area))


def staggered_sphere(rows=40, cols=16):
    """Unit sphere in rows of ``cols`` vertices, alternate rows turned by half a cell:
    the triangles between rows are flat and obtuse (a quarter of the cotangent
    weights negative, as on TOSCA_r), the kind of mesh the plain heat method fails on."""
    th = np.pi * np.arange(1, rows + 1) / (rows + 1)
    ph = 2 * np.pi * (np.arange(cols)[None, :] + 0.5 * (np.arange(rows) % 2)[:, None]) / cols
    s = np.sin(th)[:, None]
    V = np.stack([s * np.cos(ph), s * np.sin(ph), np.cos(th)[:, None] + 0 * ph], axis=-1)
    V = np.vstack([[0, 0, 1], V.reshape(-1, 3), [0, 0, -1]])
    idx = 1 + np.arange(rows * cols).reshape(rows, cols)
    j, j1 = np.arange(cols), (np.arange(cols) + 1) % cols
    F = [
        np.c_[np.zeros(cols, int), idx[0, j], idx[0, j1]],
        np.c_[np.full(cols, len(V) - 1), idx[-1, j1], idx[-1, j]],
    ]
    for i in range(rows - 1):
        a, b = idx[i], idx[i + 1]
        if i % 2 == 0:  # b[j] lies between a[j] and a[j + 1]
            F += [np.c_[a[j], b[j], a[j1]], np.c_[b[j], b[j1], a[j1]]]
        else:  # a[j] lies between b[j] and b[j + 1]
            F += [np.c_[a[j], b[j1], a[j1]], np.c_[a[j], b[j], b[j1]]]
    F = np.vstack(F)
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    inward = (n * V[F].mean(axis=1)).sum(axis=1) < 0
    F[inward] = F[inward][:, ::-1]
    return V, F


def _exact(V, F, sources):
    import igl

    none = np.array([], dtype=np.int64)
    return np.array([igl.exact_geodesic(V, F, np.array([s]), none, np.arange(len(V)), none) for s in sources])


def _dijkstra(V, F, sources):
    E = np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    w = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    G = sp.coo_matrix((w, (E[:, 0], E[:, 1])), shape=(len(V),) * 2).tocsr()
    return dijkstra(G.maximum(G.T), indices=sources)


def test_geodesics_close_to_exact(ellipsoid):
    V, F = ellipsoid
    d = Geodesics(V, F).distances([0])[0]
    ex = _exact(V, F, [0])[0]
    assert np.abs(d - ex).mean() / ex.mean() < 0.02


def test_geodesics_right_on_obtuse_triangles():
    V, F = staggered_sphere()
    W, _ = laplacian(V, F)
    off = W.tocoo()
    assert (off.data[off.row != off.col] > 0).mean() > 0.2  # many negative cotangent weights
    src = [0, 5, 300]
    d = Geodesics(V, F).distances(src)
    ex = _exact(V, F, src)
    assert np.abs(d - ex).mean() / ex.mean() < 0.02  # the plain cotangent heat method: 0.12
    great_circle = np.arccos(np.clip(V[src] @ V.T, -1.0, 1.0))
    assert np.abs(d - great_circle).mean() / great_circle.mean() < 0.03
    # bounds: below the shortest edge path; above the chord away from the source
    # (the heat method's smoothing shortens distances of a few edges)
    chord = np.linalg.norm(V[src][:, None] - V[None], axis=2)
    assert (d <= _dijkstra(V, F, src) + 1e-9).all()
    far = chord > 0.8
    assert (d[far] >= 0.98 * chord[far]).all()


def test_geodesics_separate_components_and_loose_vertices():
    V, F = icosphere(2)
    V2 = np.vstack([V, V + [5.0, 0, 0], [[9.0, 9, 9]]])  # a second sphere and a loose vertex
    F2 = np.vstack([F, F + len(V)])
    d = Geodesics(V2, F2).distances([0, len(V2) - 1])
    assert np.isfinite(d[0, : len(V)]).all() and np.isinf(d[0, len(V) :]).all()
    assert d[1, -1] == 0.0 and np.isinf(d[1, :-1]).all()
    with pytest.raises(InputError, match="no surface path between vertices"):
        geodesic_error(np.zeros(len(V2), dtype=int), V2, F2, np.array([len(V)]), np.array([len(V)]))


@pytest.mark.parametrize("name", ["nonIsometric/off/8_man_01", "Isometric/off/cat1"])
def test_geodesics_on_tosca_meet_dijkstra(name):
    path = os.path.join(DATA, "TOSCA_r", name + ".off")
    if not os.path.exists(path):
        pytest.skip("TOSCA_r data not available")
    import sfop

    V, F = sfop.read_mesh(path)
    d = Geodesics(V, F).distances([0])[0]
    dj = _dijkstra(V, F, [0])[0]
    # the edge path is at most a few percent longer than the geodesic on a fine mesh
    assert 0.95 * dj.max() <= d.max() <= 1.01 * dj.max()  # the plain cotangent heat method: 0.14


def test_mirrored_map_is_flagged(ellipsoid):
    V, F = ellipsoid
    mirror = cKDTree(V).query(V * [-1.0, 1.0, 1.0])[1]
    idx = np.arange(0, len(V), 3)
    geo = Geodesics(V, F, memo=True)  # both maps measured from the same rows
    flipped = geodesic_error(mirror, V, F, idx, idx, gt_b_sym=mirror[idx], geo=geo)
    right = geodesic_error(np.arange(len(V)), V, F, idx, idx, gt_b_sym=mirror[idx], geo=geo)
    assert flipped.is_flip and flipped.summary()["symmetric_flip"] is True
    assert not right.is_flip and flipped.mean > 0.1


def test_cli_eval_output(tmp_path, example_paths):
    gt = os.path.join(os.path.dirname(example_paths[0]), "gt.txt")
    r = CliRunner().invoke(main, ["eval", *example_paths, gt, "--gt", gt])
    assert r.exit_code == 0, r.output
    assert r.output == (
        "mean geodesic error 0.000 (x100, normalised by sqrt(area); 2562 points, heat-method geodesics)\n"
    )
    pairs = tmp_path / "pairs.txt"
    g = np.loadtxt(gt, dtype=int)
    np.savetxt(pairs, np.c_[np.arange(len(g)), g][:100], fmt="%d")
    r = CliRunner().invoke(main, ["eval", *example_paths, gt, "--gt", str(pairs), "--json"])
    out = json.loads(r.output)
    assert out["n_points"] == 100 and out["mean"] == 0.0 and len(out["curve"]["share"]) == 101


def test_cli_eval_bad_inputs(tmp_path, example_paths):
    m = tmp_path / "m.txt"
    m.write_text("0\n1\n")
    r = CliRunner().invoke(main, ["eval", *example_paths, str(m), "--gt", str(m)])
    assert r.exit_code == 1 and "map has 2 lines but the source mesh has 2562 vertices" in r.output
    r = CliRunner().invoke(main, ["eval", *example_paths, str(m)])
    assert r.exit_code == 2
