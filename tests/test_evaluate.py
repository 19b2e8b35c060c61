import json
import os

import numpy as np
import pytest
from click.testing import CliRunner
from scipy.spatial import cKDTree

from sfop.evaluate import HeatGeodesics, geodesic_error
from sfop.geometry import icosphere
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


def test_shift_to_known_vertex_gives_that_distance(ellipsoid):
    import igl

    V, F = ellipsoid
    i = 17
    exact = igl.exact_geodesic(
        V, F, np.array([i]), np.array([], dtype=np.int64), np.arange(len(V)), np.array([], dtype=np.int64)
    )
    j = int(np.argmin(np.abs(exact - 0.5)))  # a vertex about 0.5 away along the surface
    p2p = np.arange(len(V))
    p2p[i] = j
    ev = geodesic_error(p2p, V, F, np.array([i, 3]), np.array([i, 3]), normalize="none")
    assert ev.errors[0] == pytest.approx(exact[j], rel=0.1) and ev.errors[1] == 0.0
    area_norm = geodesic_error(p2p, V, F, np.array([i]), np.array([i]))
    assert area_norm.errors[0] == pytest.approx(ev.errors[0] / np.sqrt(HeatGeodesics(V, F).area))


def test_heat_geodesics_close_to_exact(ellipsoid):
    import igl

    V, F = ellipsoid
    d = HeatGeodesics(V, F).distances([0])[0]
    ex = igl.exact_geodesic(
        V, F, np.array([0]), np.array([], dtype=np.int64), np.arange(len(V)), np.array([], dtype=np.int64)
    )
    assert np.abs(d - ex).mean() / ex.mean() < 0.05


def test_mirrored_map_is_flagged(ellipsoid):
    V, F = ellipsoid
    mirror = cKDTree(V).query(V * [-1.0, 1.0, 1.0])[1]
    idx = np.arange(len(V))
    flipped = geodesic_error(mirror, V, F, idx, idx, gt_b_sym=mirror)
    right = geodesic_error(idx, V, F, idx, idx, gt_b_sym=mirror)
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
