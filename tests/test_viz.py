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
