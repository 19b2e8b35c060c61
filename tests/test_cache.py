import os

import numpy as np
from click.testing import CliRunner

import sfop
from sfop import cache
from sfop_cli.main import main


def test_key_changes_with_parameters_and_content(mesh_a):
    V, F = mesh_a
    k0 = cache.shape_key(V, F, 100, 100)
    assert k0 == cache.shape_key(V.copy(), F.copy(), 100, 100)
    assert k0 != cache.shape_key(V, F, 101, 100)
    assert k0 != cache.shape_key(V, F, 100, 50)
    V2 = V.copy()
    V2[0, 0] += 1e-9
    assert k0 != cache.shape_key(V2, F, 100, 100)
    assert k0 != cache.shape_key(V, F[:, [1, 2, 0]], 100, 100)


def test_cache_roundtrip_and_corrupt_entry_recovered(tmp_path, example_paths, caplog, monkeypatch):
    import logging
    monkeypatch.setattr(logging.getLogger("sfop"), "propagate", True)
    caplog.set_level(logging.WARNING, logger="sfop")  # CLI tests may leave it at ERROR
    d = str(tmp_path / "c")
    s1 = sfop.prepare(example_paths[0], k=40, cache_dir=d)
    files = os.listdir(d)
    assert len(files) == 1 and files[0].endswith(".npz")
    s2 = sfop.prepare(example_paths[0], k=40, cache_dir=d)
    np.testing.assert_array_equal(s1.spectrum.evecs, s2.spectrum.evecs)
    np.testing.assert_array_equal(s1.descriptors, s2.descriptors)
    with open(os.path.join(d, files[0]), "wb") as fh:
        fh.write(b"garbage")
    s3 = sfop.prepare(example_paths[0], k=40, cache_dir=d)
    assert "unreadable" in caplog.text
    np.testing.assert_allclose(np.abs(s3.spectrum.evecs), np.abs(s1.spectrum.evecs), atol=1e-8)
    assert cache.load(d, files[0][:-4]) is not None   # rewritten correctly


def test_cli_prepare_then_match_uses_cache(tmp_path, example_paths):
    d = tmp_path / "c"
    r = CliRunner().invoke(main, ["prepare", *example_paths, "--cache", str(d)])
    assert r.exit_code == 0, r.output
    assert len(os.listdir(d)) == 2
    out = tmp_path / "m.txt"
    r = CliRunner().invoke(main, ["match", *example_paths, "-o", str(out), "-v", "-p", "meyer"],
                           env={"SFOP_CACHE": str(d)})
    assert r.exit_code == 0, r.output
    assert r.output.count("spectrum from cache") == 2
    assert len(os.listdir(d)) == 2
