import os

import numpy as np
import pytest
from click.testing import CliRunner

import sfop
from sfop_cli.main import main

pytest.importorskip("matplotlib")


def test_show_writes_nonblank_panels(tmp_path, example_paths, example_gt):
    import matplotlib.image as mpimg

    gt = os.path.join(os.path.dirname(example_paths[0]), "gt.txt")
    out = tmp_path / "pair.png"
    r = CliRunner().invoke(main, ["show", *example_paths, gt, "-o", str(out), "--gt", gt])
    assert r.exit_code == 0, r.output
    img = mpimg.imread(str(out))
    assert img.shape[0] == 400 and 900 < img.shape[1] < 1400  # three panels of one height
    w = img.shape[1] // 3
    for i in range(3):  # each third holds a panel filled by its shape
        assert coverage(img[40:, i * w : (i + 1) * w]) > 0.4


def coverage(img):
    """Share of an image's pixels that are not the white background."""
    return float((np.abs(img[..., :3] - 1.0).sum(axis=2) > 0.05).mean())


@pytest.mark.slow
def test_show_fills_the_picture_on_a_faust_pair(tmp_path, faust_dir):
    import matplotlib.image as mpimg

    a, b = (os.path.join(faust_dir, "off", f"tr_reg_08{i}.off") for i in (0, 1))
    m = tmp_path / "m.txt"
    n_a, n_b = len(sfop.read_mesh(a)[0]), len(sfop.read_mesh(b)[0])
    m.write_text("\n".join(str(i % n_b) for i in range(n_a)) + "\n")  # any valid map: coverage is geometry
    out = tmp_path / "pair.png"
    r = CliRunner().invoke(main, ["show", a, b, str(m), "-o", str(out)])
    assert r.exit_code == 0, r.output
    assert coverage(mpimg.imread(str(out))) >= 0.25


def test_refinement_mask_is_the_sfop_mask_and_penalty_vanishes_on_the_diagonal():
    from sfop.refine import sfop_mask
    from sfop.viz import penalty_mask, refinement_mask

    lam = np.linspace(0, 1, 30)
    for bank in ("meyer", "heat", "jacobi"):
        st = sfop.load_preset(bank).stages[0]
        H = st.bank(lam, 1.0)
        np.testing.assert_allclose(refinement_mask(H), sfop_mask(H, H), rtol=1e-12)
        P = penalty_mask(H)
        assert np.allclose(np.diag(P), 0) and (P >= 0).all() and P.max() > 0
    H = sfop.load_preset("meyer").stages[0].bank(lam, 1.0)  # a tight frame: G = 1, W = H^T H
    np.testing.assert_allclose(refinement_mask(H), H.T @ H, atol=1e-12)


def test_transfer_colors_follow_the_map():
    from sfop.viz import position_colors, transfer_colors

    Vb = np.random.default_rng(0).normal(size=(50, 3))
    cb = position_colors(Vb)
    assert cb.min() >= 0.1 - 1e-12 and cb.max() <= 0.9 + 1e-12
    p2p = np.random.default_rng(1).integers(0, 50, 30)
    np.testing.assert_array_equal(transfer_colors(p2p, cb), cb[p2p])


def test_show_refuses_a_bad_map(tmp_path, example_paths):
    m = tmp_path / "m.txt"
    m.write_text("0\n")
    out = tmp_path / "p.png"
    r = CliRunner().invoke(main, ["show", *example_paths, str(m), "-o", str(out)])
    assert r.exit_code == 1 and "map has 1 lines" in r.output and not out.exists()


def test_colored_ply_one_colour_per_vertex(tmp_path, example_paths):
    import trimesh

    out = tmp_path / "col"
    r = CliRunner().invoke(
        main, ["match", *example_paths, "-o", str(tmp_path / "m.txt"), "-p", "meyer", "--colored", str(out)]
    )
    assert r.exit_code == 0, r.output
    p2p = np.loadtxt(tmp_path / "m.txt", dtype=int)
    a = trimesh.load(str(out / "a.ply"), process=False)
    b = trimesh.load(str(out / "b.ply"), process=False)
    ca, cb = a.visual.vertex_colors[:, :3], b.visual.vertex_colors[:, :3]
    assert ca.shape == (2562, 3) and cb.shape == (3000, 3)
    np.testing.assert_array_equal(ca, cb[p2p])  # the transfer goes through the map
    assert len(np.unique(cb, axis=0)) > 100  # a real colour field, not one colour


def test_colored_from_a_cloud_and_checked_before_matching(tmp_path, example_paths, mesh_a, monkeypatch):
    import trimesh

    import sfop

    V = mesh_a[0][::4]
    np.savetxt(tmp_path / "a.xyz", V)
    out, m = tmp_path / "col", tmp_path / "m.txt"
    args = [
        "match",
        str(tmp_path / "a.xyz"),
        example_paths[1],
        "-o",
        str(m),
        "-p",
        "fast",
        "--colored",
        str(out),
    ]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 0, r.output
    p2p = np.loadtxt(m, dtype=int)
    a = trimesh.load(str(out / "a.ply"), process=False)  # a cloud: vertices, no faces
    b = trimesh.load(str(out / "b.ply"), process=False)
    assert isinstance(a, trimesh.PointCloud) and len(a.vertices) == len(V)
    np.testing.assert_array_equal(a.colors[:, :3], b.visual.vertex_colors[p2p, :3])
    # a colored output that cannot be written fails before any matching: no map written
    m.unlink()
    monkeypatch.setattr(sfop, "match", lambda *a, **kw: pytest.fail("matched"))
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 1 and f"{out / 'a.ply'}: output exists; use --force" in r.output
    assert not m.exists()


def test_filters_plot_values_equal_bank(tmp_path):
    import sfop
    from sfop.viz import plot_bank

    sched = sfop.load_preset("default")
    lam, values = plot_bank(sched, str(tmp_path / "bank.png"))
    for st, H in zip(sched.stages, values, strict=True):
        np.testing.assert_array_equal(H, st.bank(lam, 1.0))
    assert (tmp_path / "bank.png").stat().st_size > 10000
    r = CliRunner().invoke(main, ["filters", "show", "meyer"])
    assert r.exit_code == 0 and "stages[0]: meyer" in r.output and r.output.count("\n  h") == 6


def test_eval_plot_several_maps(tmp_path, example_paths):
    import matplotlib.image as mpimg

    gt = os.path.join(os.path.dirname(example_paths[0]), "gt.txt")
    shifted = tmp_path / "s.txt"
    g = np.loadtxt(gt, dtype=int)
    np.savetxt(shifted, np.roll(g, 1), fmt="%d")
    out = tmp_path / "curve.png"
    r = CliRunner().invoke(main, ["eval", *example_paths, gt, str(shifted), "--gt", gt, "--plot", str(out)])
    assert r.exit_code == 0, r.output
    lines = r.output.strip().splitlines()
    assert lines[0].startswith(f"{gt}: mean geodesic error 0.000") and len(lines) == 2
    assert mpimg.imread(str(out)).shape[:2] == (400, 500)


def test_filters_plot_against_another_schedule(tmp_path):
    import matplotlib.image as mpimg

    import sfop
    from sfop.viz import plot_bank

    fitted, default = sfop.load_preset("meyer"), sfop.load_preset("default")
    lam, values = plot_bank(fitted, str(tmp_path / "one.png"), against=default)
    stages = fitted.stages + default.stages
    assert len(values) == len(stages)
    for st, H in zip(stages, values, strict=True):
        np.testing.assert_array_equal(H, st.bank(lam, 1.0))
    out = tmp_path / "two.png"
    r = CliRunner().invoke(main, ["filters", "plot", "meyer", "--against", "default", "-o", str(out)])
    assert r.exit_code == 0, r.output
    # one column per stage of either schedule
    assert mpimg.imread(str(out)).shape[1] == 4 * len(stages) * 100
    r = CliRunner().invoke(
        main, ["filters", "plot", "meyer", "--against", "nosuch", "-o", str(tmp_path / "x.png")]
    )
    assert r.exit_code == 1 and "unknown preset 'nosuch'" in r.output and not (tmp_path / "x.png").exists()
