import os

import numpy as np
import pytest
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
    # no spectrum computed again (a self-symmetry entry may have been added)
    assert len([f for f in os.listdir(d) if "-symmetry" not in f]) == 2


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


def test_self_symmetry_kept_beside_the_cached_shape(tmp_path, example_paths, caplog, monkeypatch):
    import logging

    from sfop import symmetry as sym

    monkeypatch.setattr(logging.getLogger("sfop"), "propagate", True)
    caplog.set_level(logging.WARNING, logger="sfop")
    d = str(tmp_path / "c")
    s1 = sfop.prepare(example_paths[0], k=60, cache_dir=d)
    assert s1.cache_entry[0] == d and len(os.listdir(d)) == 1
    q1 = sym.symmetry_map(s1)
    entry = os.path.join(d, s1.cache_entry[1] + sym.SYMMETRY_ENTRY + ".npz")
    assert os.path.exists(entry) and len(os.listdir(d)) == 2
    # a shape read from the cache reads its symmetry there: none is computed
    real = sym.rank_initial_maps
    monkeypatch.setattr(sym, "rank_initial_maps", lambda *a, **kw: pytest.fail("computed again"))
    s2 = sfop.prepare(example_paths[0], k=60, cache_dir=d)
    assert s2.symmetry is None and np.array_equal(sym.symmetry_map(s2), q1)
    # one computed with other settings is computed again, silently, and replaced
    monkeypatch.setattr(sym, "rank_initial_maps", real)
    monkeypatch.setattr(sym, "SYMMETRY_CANDIDATES", sym.SYMMETRY_CANDIDATES[:4])
    s3 = sfop.prepare(example_paths[0], k=60, cache_dir=d)
    q3 = sym.symmetry_map(s3)
    assert "unreadable" not in caplog.text
    with np.load(entry) as z:
        assert str(z["settings"]) == sym._symmetry_settings() and np.array_equal(z["symmetry"], q3)
    # an entry that is not a map of the shape's vertices: reported and computed again
    np.savez(
        entry,
        format=cache.FORMAT,
        key=s1.cache_entry[1] + sym.SYMMETRY_ENTRY,
        symmetry=q1[:10],
        settings=sym._symmetry_settings(),
    )
    s4 = sfop.prepare(example_paths[0], k=60, cache_dir=d)
    assert np.array_equal(sym.symmetry_map(s4), q3)
    assert "unreadable (not a map of this shape's vertices)" in caplog.text
    # a shape prepared without a cache keeps its symmetry in memory only
    s5 = sfop.prepare(example_paths[0], k=60)
    assert s5.cache_entry is None and np.array_equal(sym.symmetry_map(s5), q3)
