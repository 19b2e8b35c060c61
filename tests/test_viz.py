import os

import numpy as np
import pytest
from click.testing import CliRunner

from sfop_cli.main import main

pytest.importorskip("matplotlib")


def test_show_writes_nonblank_panels(tmp_path, example_paths, example_gt):
    import matplotlib.image as mpimg
    gt = os.path.join(os.path.dirname(example_paths[0]), "gt.txt")
    out = tmp_path / "pair.png"
    r = CliRunner().invoke(main, ["show", *example_paths, gt, "-o", str(out), "--gt", gt])
    assert r.exit_code == 0, r.output
    img = mpimg.imread(str(out))
    assert img.shape[:2] == (400, 1200)
    for i in range(3):   # each third holds a panel that is not blank
        panel = img[40:, i * 400:(i + 1) * 400, :3]
        assert (np.abs(panel - 1.0).sum(axis=2) > 0.1).mean() > 0.05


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
    r = CliRunner().invoke(main, ["match", *example_paths, "-o", str(tmp_path / "m.txt"), "-p", "meyer",
                                  "--colored", str(out)])
    assert r.exit_code == 0, r.output
    p2p = np.loadtxt(tmp_path / "m.txt", dtype=int)
    a = trimesh.load(str(out / "a.ply"), process=False)
    b = trimesh.load(str(out / "b.ply"), process=False)
    ca, cb = a.visual.vertex_colors[:, :3], b.visual.vertex_colors[:, :3]
    assert ca.shape == (2562, 3) and cb.shape == (3000, 3)
    np.testing.assert_array_equal(ca, cb[p2p])          # the transfer goes through the map
    assert len(np.unique(cb, axis=0)) > 100              # a real colour field, not one colour


def test_filters_plot_values_equal_bank(tmp_path):
    import sfop
    from sfop.viz import plot_bank
    sched = sfop.load_preset("default")
    lam, values = plot_bank(sched, str(tmp_path / "bank.png"))
    for st, H in zip(sched.stages, values):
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
