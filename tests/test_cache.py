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
    assert cache.load(d, files[0][:-4]) is not None  # rewritten correctly


def test_cli_prepare_then_match_uses_cache(tmp_path, example_paths):
    d = tmp_path / "c"
    r = CliRunner().invoke(main, ["prepare", *example_paths, "--cache", str(d)])
    assert r.exit_code == 0, r.output
    assert len(os.listdir(d)) == 2
    out = tmp_path / "m.txt"
    r = CliRunner().invoke(
        main, ["match", *example_paths, "-o", str(out), "-v", "-p", "meyer"], env={"SFOP_CACHE": str(d)}
    )
    assert r.exit_code == 0, r.output
    assert r.output.count("spectrum from cache") == 2
    assert len(os.listdir(d)) == 2


def test_initial_map_operators_cached_and_checked(tmp_path, example_paths, caplog, monkeypatch):
    import logging

    from sfop.init import fmap_operators

    monkeypatch.setattr(logging.getLogger("sfop"), "propagate", True)
    caplog.set_level(logging.WARNING, logger="sfop")
    d = str(tmp_path / "c")
    s1 = sfop.prepare(example_paths[0], k=60, cache_dir=d)
    s2 = sfop.prepare(example_paths[0], k=60, cache_dir=d)
    assert s2.operators is not None and s2 is not s1
    o1, o2 = fmap_operators(s1, 50), fmap_operators(s2, 50)
    for name in ("P", "X", "Q"):
        np.testing.assert_array_equal(getattr(o1, name), getattr(o2, name))
    # the memoised operators sliced to a smaller size equal a fresh computation there
    fresh = sfop.Shape(spectrum=s1.spectrum, descriptors=s1.descriptors)
    o2, of = fmap_operators(s2, 20), fmap_operators(fresh, 20)
    for name in ("P", "X", "Q"):
        np.testing.assert_allclose(getattr(o2, name), getattr(of, name), rtol=1e-10, atol=1e-12)
    # an entry whose operators do not fit its spectrum is recomputed, with a warning
    path = os.path.join(d, os.listdir(d)[0])
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    arrays["op_Q"] = arrays["op_Q"][:, :10]
    np.savez(path, **arrays)
    s3 = sfop.prepare(example_paths[0], k=60, cache_dir=d)
    assert "unreadable (inconsistent operators)" in caplog.text
    assert s3.operators[5].Q.shape == s1.operators[5].Q.shape
