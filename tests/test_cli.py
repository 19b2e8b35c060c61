import json
import os
import sys

import numpy as np
import pytest
from click.testing import CliRunner

import sfop
import sfop.symmetry
from sfop_cli.main import main


@pytest.fixture
def runner():
    return CliRunner()


def run(runner, *args):
    return runner.invoke(main, [str(a) for a in args], catch_exceptions=False)


# each preset's mean geodesic error (x100) on the example pair is at most this: measured
# 2026-12-15 (default 2.68, fast 2.67, heat 2.75, jacobi 2.74, meyer 2.75, zoomout 2.65;
# nonisometric 2.71 on 2026-12-17), plus 15%; a map that is merely the right length scores about 50
PRESET_ERROR = {
    "default": 3.1,
    "fast": 3.1,
    "heat": 3.2,
    "jacobi": 3.2,
    "meyer": 3.2,
    "nonisometric": 3.1,
    "zoomout": 3.1,
}


@pytest.mark.parametrize("preset", sfop.preset_names())
def test_each_preset_end_to_end(runner, tmp_path, example_paths, example_error, preset):
    out = tmp_path / "map.txt"
    r = run(runner, "match", *example_paths, "-o", out, "--preset", preset)
    assert r.exit_code == 0, r.output
    n_a = len(sfop.read_mesh(example_paths[0])[0])
    Vb, Fb = sfop.read_mesh(example_paths[1])
    p2p = sfop.read_map(out, n_a, len(Vb))
    assert 100 * example_error(p2p) < PRESET_ERROR[preset]


def test_missing_target_fails_before_any_spectrum(runner, tmp_path, example_paths, no_eigensolve):
    out = tmp_path / "m.txt"
    missing = tmp_path / "missing.off"
    r = runner.invoke(main, ["match", example_paths[0], str(missing), "-o", str(out)])
    assert r.exit_code == 1 and r.output.strip() == f"sfop: error: {missing}: no such file"
    assert not out.exists()
    with pytest.raises(sfop.MeshError, match="no such file"):
        sfop.match(example_paths[0], str(missing))


def test_library_boundary_says_what_it_expected(example_paths, no_eigensolve):
    with pytest.raises(
        sfop.InputError,
        match=r"expected a mesh file path, a \(V, F\) pair of arrays, a \(V, None\) point cloud "
        r"or a prepared Shape, got an array of shape \(3, 3\)",
    ):
        sfop.match(np.zeros((3, 3)), example_paths[1])
    with pytest.raises(sfop.MeshError, match="faces must be an"):
        sfop.match((np.zeros((4, 3)), np.zeros(4, int)), example_paths[1])
    with pytest.raises(sfop.InputError, match="samples must be 'auto' or a non-negative integer"):
        sfop.match(*example_paths, samples=-1)
    with pytest.raises(sfop.InputError, match="p2p_init must hold one vertex of b"):
        sfop.match(*example_paths, p2p_init=np.zeros(5, int))
    with pytest.raises(sfop.FilterBankError, match="init.directions: expected one of auto, both, forward"):
        sfop.match(*example_paths, init={"directions": "sideways"})


def test_one_based_fmap_and_custom_bank(runner, tmp_path, example_paths):
    bank = os.path.join(os.path.dirname(example_paths[0]), "custom_bank.json")
    r0 = run(runner, "match", *example_paths, "-o", tmp_path / "m0.txt", "-f", bank, "-k", "100")
    r1 = run(
        runner,
        "match",
        *example_paths,
        "-o",
        tmp_path / "m1.txt",
        "-f",
        bank,
        "--one-based",
        "--fmap",
        tmp_path / "C.txt",
        "-k",
        "100",
    )
    assert r0.exit_code == 0 and r1.exit_code == 0, r0.output + r1.output
    m0 = np.loadtxt(tmp_path / "m0.txt", dtype=int)
    m1 = np.loadtxt(tmp_path / "m1.txt", dtype=int)
    np.testing.assert_array_equal(m1, m0 + 1)
    assert np.loadtxt(tmp_path / "C.txt").shape == (100, 100)


def test_verbose_prints_timings(runner, tmp_path, example_paths):
    r = runner.invoke(
        main, ["match", *example_paths, "-o", str(tmp_path / "m.txt"), "-v", "--preset", "meyer"]
    )
    assert r.exit_code == 0
    for stage in ("spectrum_a", "spectrum_b", "init", "refine", "write", "wall"):
        assert f"sfop: {stage}" in r.output


def test_presets_listing(runner):
    r = run(runner, "presets")
    lines = r.output.strip().splitlines()
    assert [ln.split()[0] for ln in lines] == sfop.preset_names()
    assert all(len(ln.split(None, 1)) == 2 for ln in lines)


def test_help_shows_examples(runner):
    r = run(runner, "match", "--help")
    assert "sfop match examples/a.off examples/b.off -o map.txt" in r.output


def _tet_off(path, extra=""):
    path.write_text("OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n" + extra)
    return path


BAD_CASES = {
    "missing file": (lambda d, ex: [d / "nope.off", ex[1]], "nope.off: no such file"),
    "unknown extension": (
        lambda d, ex: [(d / "m.abc").write_text("x") and d / "m.abc", ex[1]],
        "unknown extension '.abc'; expected a mesh (.off, .obj, .ply, .stl) or a point cloud (.ply, .xyz)",
    ),
    "empty mesh": (
        lambda d, ex: [(d / "e.off").write_text("OFF\n0 0 0\n") and d / "e.off", ex[1]],
        "e.off: empty mesh",
    ),
    "nan": (
        lambda d, ex: [
            (d / "n.off").write_text("OFF\n3 1 0\n0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n") and d / "n.off",
            ex[1],
        ],
        "non-finite coordinates",
    ),
    "index range": (
        lambda d, ex: [
            (d / "r.off").write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n") and d / "r.off",
            ex[1],
        ],
        "out of range",
    ),
    "too small for k": (lambda d, ex: [_tet_off(d / "t.off"), ex[1]], "t.off: mesh too small for k="),
}


@pytest.mark.parametrize("case", sorted(BAD_CASES))
def test_bad_mesh_input(runner, tmp_path, example_paths, case):
    make, msg = BAD_CASES[case]
    src, tgt = make(tmp_path, example_paths)
    out = tmp_path / "map.txt"
    r = runner.invoke(main, ["match", str(src), str(tgt), "-o", str(out)])
    assert r.exit_code == 1, r.output
    lines = r.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("sfop: error: ") and msg in lines[0], r.output
    assert "Traceback" not in r.output
    assert not out.exists()
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".map.txt")] == []


def test_bad_filter_bank(runner, tmp_path, example_paths):
    bank = tmp_path / "bank.json"
    bank.write_text(
        '{"stages": [{"family": "jacobi", "order": 8, "filters": 6, "sizes": 50,'
        ' "coefficients": [[0,0,0,0,0,0,0,0,0]]}]}'
    )
    out = tmp_path / "map.txt"
    r = runner.invoke(main, ["match", *example_paths, "-o", str(out), "-f", str(bank)])
    assert r.exit_code == 1
    assert r.output.strip() == (
        f"sfop: error: {bank}: stages[0].coefficients: expected 6 rows of 9 numbers, got 1 rows"
    )
    assert not out.exists()


def test_inconsistent_bank_G_vanishes(runner, tmp_path, example_paths):
    bank = tmp_path / "bank.json"
    bank.write_text('{"stages": [{"family": "heat", "times": [1e6], "relative": true, "sizes": 40}]}')
    out = tmp_path / "map.txt"
    r = runner.invoke(main, ["match", *example_paths, "-o", str(out), "-f", str(bank), "-k", "40"])
    assert r.exit_code == 1
    assert "stages[0]: sum of squared filters G vanishes" in r.output
    assert not out.exists()


def test_unwritable_output(runner, tmp_path, example_paths):
    out = tmp_path / "no" / "map.txt"
    r = runner.invoke(main, ["match", *example_paths, "-o", str(out)])
    assert r.exit_code == 1 and "cannot write output, directory" in r.output


def test_missing_source_keeps_existing_output(runner, tmp_path, example_paths):
    out = tmp_path / "map.txt"
    out.write_text("precious\n")
    r = runner.invoke(
        main, ["match", str(tmp_path / "nope.off"), example_paths[1], "-o", str(out), "--force"]
    )
    assert r.exit_code == 1 and out.read_text() == "precious\n"


@pytest.mark.parametrize(
    "args",
    [
        ["match", "a.off"],
        ["match", "a.off", "b.off"],
        ["match", "a.off", "b.off", "-o", "m.txt", "-p", "x", "-f", "y.json"],
        ["match", "a.off", "b.off", "-o", "m.txt", "-k", "1"],
    ],
)
def test_usage_errors_exit_2(runner, args):
    assert runner.invoke(main, args).exit_code == 2


@pytest.mark.parametrize("flag", ["--samples", "--contest-samples"])
def test_sample_counts_are_checked(runner, tmp_path, example_paths, flag):
    out = tmp_path / "m.txt"
    r = runner.invoke(main, ["match", *example_paths, "-o", str(out), flag, "many"])
    assert r.exit_code == 2 and not out.exists()
    expected = f"Error: Invalid value for {flag}: expected 'auto' or a non-negative integer, got 'many'"
    assert expected in r.output


def test_unknown_preset_is_input_error(runner, tmp_path, example_paths):
    r = runner.invoke(main, ["match", *example_paths, "-o", str(tmp_path / "m.txt"), "-p", "nope"])
    assert r.exit_code == 1 and "unknown preset 'nope'" in r.output


def test_two_components_and_quads_are_reported_and_matched(runner, tmp_path):
    from sfop.geometry import icosphere

    V, F = icosphere(3)
    V2 = np.vstack([V * [1.0, 0.8, 1.3], V * 0.6 + [3.0, 0, 0]])
    F2 = np.vstack([F, F + len(V)])
    a, b, c = F2[0]
    # the neighbour of face 0 across its edge c -> a holds the directed edge a -> c
    g = next(i for i, f in enumerate(F2) for r in range(3) if (f[r], f[(r + 1) % 3]) == (a, c))
    d = next(v for v in F2[g] if v not in (a, c))
    rest = np.delete(F2, [0, g], axis=0)
    src = tmp_path / "two.off"
    with open(src, "w") as fh:  # faces 0 and g written as one quad (a, b, c, d)
        fh.write(f"OFF\n{len(V2)} {len(rest) + 1} 0\n")
        np.savetxt(fh, V2)
        fh.write(f"4 {a} {b} {c} {d}\n")
        np.savetxt(fh, np.c_[np.full(len(rest), 3), rest], fmt="%d")
    bank = tmp_path / "small.json"
    bank.write_text(
        json.dumps(
            {
                "init": {"candidates": []},
                "stages": [{"family": "zoomout", "sizes": {"start": 10, "stop": 40, "step": 10}}],
            }
        )
    )
    out = tmp_path / "map.txt"
    r = runner.invoke(main, ["match", str(src), str(src), "-o", str(out), "-f", str(bank), "-k", "40"])
    assert r.exit_code == 0, r.output
    assert f"{src}: 1 polygon faces with more than 3 vertices were fan-triangulated" in r.output
    assert f"{src}: mesh has 2 connected components; matching them together" in r.output
    p2p = np.loadtxt(out, dtype=int)
    assert p2p.shape == (len(V2),) and p2p.max() < len(V2)


FAST_BANK = json.dumps(
    {
        "init": {"candidates": []},
        "stages": [{"family": "zoomout", "sizes": {"start": 10, "stop": 30, "step": 10}}],
    }
)


def test_existing_output_needs_force(runner, tmp_path, example_paths):
    bank = tmp_path / "fast.json"
    bank.write_text(FAST_BANK)
    out = tmp_path / "map.txt"
    out.write_text("precious\n")
    args = ["match", *example_paths, "-o", str(out), "-f", str(bank), "-k", "30"]
    r = runner.invoke(main, args)
    assert r.exit_code == 1
    assert r.output.strip() == f"sfop: error: {out}: output exists; use --force to overwrite it"
    assert out.read_text() == "precious\n"
    r = runner.invoke(main, args + ["--force"])
    assert r.exit_code == 0, r.output
    assert len(out.read_text().splitlines()) == 2562
    png = tmp_path / "bank.png"
    png.write_bytes(b"x")
    r = runner.invoke(main, ["filters", "plot", "meyer", "-o", str(png)])
    assert r.exit_code == 1 and "output exists; use --force" in r.output and png.read_bytes() == b"x"


def test_failed_run_keeps_existing_output(runner, tmp_path, example_paths):
    out = tmp_path / "map.txt"
    out.write_text("precious\n")
    bad = tmp_path / "bad.json"
    bad.write_text('{"stages": [{"family": "nope"}]}')
    r = runner.invoke(main, ["match", *example_paths, "-o", str(out), "-f", str(bad), "--force"])
    assert r.exit_code == 1 and r.output.startswith("sfop: error: ")
    assert out.read_text() == "precious\n"
    assert sorted(os.listdir(tmp_path)) == ["bad.json", "map.txt"]


def test_no_unflip_skips_the_flip_check(runner, tmp_path, example_paths, monkeypatch):
    calls = []
    real = sfop.symmetry.correct_flips

    def spy(*args, **kwargs):
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(sfop.symmetry, "correct_flips", spy)
    r = run(runner, "match", *example_paths, "-o", tmp_path / "m1.txt", "--preset", "fast")
    assert r.exit_code == 0 and len(calls) == 1  # one hypothesis, one check
    r = run(runner, "match", *example_paths, "-o", tmp_path / "m2.txt", "--preset", "fast", "--no-unflip")
    assert r.exit_code == 0 and len(calls) == 1


def test_directions_option(runner, tmp_path, example_paths, monkeypatch):
    calls = []
    real = sfop.starts.rank_initial_maps

    def spy(X, Y, *args, **kwargs):
        calls.append(X.name)
        return real(X, Y, *args, **kwargs)

    monkeypatch.setattr(sfop.starts, "rank_initial_maps", spy)
    r = run(runner, "match", *example_paths, "-o", tmp_path / "m1.txt", "--directions", "both")
    assert r.exit_code == 0, r.output
    assert calls == [example_paths[0], example_paths[1]]  # a -> b, then b -> a
    r = run(runner, "match", *example_paths, "-o", tmp_path / "m2.txt", "--directions", "forward")
    assert r.exit_code == 0 and len(calls) == 3
    r = run(runner, "match", *example_paths, "-o", tmp_path / "m3.txt", "--directions", "sideways")
    assert r.exit_code == 2 and "'sideways' is not one of" in r.output
    assert not (tmp_path / "m3.txt").exists()


def test_console_script_exits_with_the_commands_status_and_freezes_the_collector(monkeypatch, capsys):
    # `sfop` runs sfop_cli.main:run: the click command's exit status, then the collector's
    # objects frozen (the interpreter's exit then skips collecting them)
    import gc

    from sfop_cli.main import run

    try:
        for argv, status in ((["sfop", "--version"], 0), (["sfop", "match"], 2)):
            gc.unfreeze()
            monkeypatch.setattr(sys, "argv", argv)
            with pytest.raises(SystemExit) as exc:
                run()
            assert exc.value.code == status
            assert gc.get_freeze_count() > 0
        out = capsys.readouterr()
        assert "version" in out.out and "Missing argument 'SOURCE'" in out.err
    finally:
        gc.unfreeze()
