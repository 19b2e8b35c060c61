import json
import os

import numpy as np
import pytest
from click.testing import CliRunner

from sfop import batch
from sfop.errors import InputError
from sfop.geometry import icosphere
from sfop.io import write_off
from sfop_cli.main import main

FAST = json.dumps(
    {
        "init": {"candidates": []},
        "stages": [{"family": "zoomout", "sizes": {"start": 10, "stop": 30, "step": 10}}],
    }
)


@pytest.fixture
def meshes(tmp_path):
    V, F = icosphere(3)
    paths = []
    for i, s in enumerate([(1, 0.8, 1.3), (1.1, 0.8, 1.2), (0.9, 0.9, 1.4)]):
        paths.append(write_off(tmp_path / f"m{i}.off", V * s, F))
    bank = tmp_path / "fast.json"
    bank.write_text(FAST)
    return paths, str(bank)


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def summary(out):
    with open(os.path.join(out, "summary.jsonl")) as fh:
        return [json.loads(ln) for ln in fh]


def test_shard_partitions_exactly():
    pairs = [batch.Pair(str(i), str(i + 1), f"p{i}") for i in range(23)]
    parts = [batch.shard(pairs, f"{i}/5") for i in range(1, 6)]
    names = [p.name for part in parts for p in part]
    assert sorted(names) == sorted(p.name for p in pairs) and len(names) == len(set(names))
    for bad in ("0/5", "6/5", "x", "1/0"):
        with pytest.raises(InputError, match="--shard"):
            batch.shard(pairs, bad)


def test_pair_list_parsing(tmp_path):
    p = tmp_path / "pairs.csv"
    p.write_text("source,target\n# comment\na.off, b.off\nsub/c.off,/abs/d.off,named\n")
    pairs = batch.read_pairs(str(p))
    assert [(os.path.basename(x.source), x.target.startswith("/"), x.name) for x in pairs] == [
        ("a.off", True, "a__b"),
        ("c.off", True, "named"),
    ]
    assert pairs[1].target == "/abs/d.off"
    p.write_text("a.off b.off c d\n")
    with pytest.raises(InputError, match=r"pairs.csv, line 1: expected 'source target \[name\]'"):
        batch.read_pairs(str(p))


def test_batch_with_a_bad_mesh_finishes_the_others(tmp_path, meshes):
    paths, bank = meshes
    bad = tmp_path / "bad.off"
    bad.write_text("OFF\n3 1 0\n0 0 0\n1 0 0\n")
    out = tmp_path / "out"
    r = run("batch", "--all-pairs", *paths, bad, "--out", out, "-f", bank, "-k", 30)
    assert r.exit_code == 1
    recs = summary(out)
    ok = [x for x in recs if x["status"] == "ok"]
    failed = [x for x in recs if x["status"] == "failed"]
    assert len(ok) == 3 and len(failed) == 3
    assert all("bad.off: file ends after 2 of 3 vertices" in x["error"] for x in failed)
    for x in ok:
        m = np.loadtxt(x["output"], dtype=int)
        assert m.shape == (642,) and m.max() < 642
    assert "3 matched, 3 failed, 0 already done" in r.output


def test_killed_batch_resumes_without_redoing(tmp_path, meshes):
    paths, bank = meshes
    out = tmp_path / "out"
    assert run("batch", "--all-pairs", *paths, "--out", out, "-f", bank, "-k", 30).exit_code == 0
    done = sorted(os.listdir(out))
    stamps = {f: os.stat(out / f).st_mtime_ns for f in done if f != "summary.jsonl"}
    os.remove(out / "m0__m2.txt")  # as if the run was killed while this pair was in flight
    r = run("batch", "--all-pairs", *paths, "--out", out, "-f", bank, "-k", 30, "--jobs", 2)
    assert r.exit_code == 0, r.output
    assert "1 matched, 0 failed, 2 already done" in r.output
    for f, t in stamps.items():
        if f != "m0__m2.txt":
            assert os.stat(out / f).st_mtime_ns == t


def test_template_mode(tmp_path, meshes):
    paths, bank = meshes
    out = tmp_path / "out"
    r = run("batch", "--template", paths[0], *paths, "--out", out, "-f", bank, "-k", 30, "--one-based")
    assert r.exit_code == 0, r.output
    assert sorted(f for f in os.listdir(out) if f.endswith(".txt")) == ["m1__m0.txt", "m2__m0.txt"]
    assert np.loadtxt(out / "m1__m0.txt", dtype=int).min() >= 1


def test_batch_ground_truth_error_in_summary(tmp_path, meshes):
    import sfop
    from sfop.evaluate import geodesic_error

    paths, bank = meshes
    gt = tmp_path / "corres"
    gt.mkdir()
    for p in paths:  # same connectivity: vertex i corresponds to vertex i
        np.savetxt(gt / (os.path.basename(p)[:-4] + ".vts"), np.arange(1, 643), fmt="%d")
    out = tmp_path / "out"
    r = run("batch", "--all-pairs", *paths, "--out", out, "-f", bank, "-k", 30, "--gt-dir", gt)
    assert r.exit_code == 0, r.output
    recs = summary(out)
    for x in recs:
        V, F = sfop.read_mesh(x["target"])
        m = np.loadtxt(x["output"], dtype=int)
        expect = 100 * geodesic_error(m, V, F, np.arange(642), np.arange(642)).mean
        assert x["geodesic_error"] == pytest.approx(expect, abs=1e-3)
    mean = np.mean([x["geodesic_error"] for x in recs])
    assert f"mean geodesic error {mean:.3f} over 3 pairs" in r.output
    os.remove(gt / "m2.vts")
    r = run("batch", "--all-pairs", *paths, "--out", out, "-f", bank, "-k", 30, "--gt-dir", gt, "--force")
    recs = summary(out)[3:]
    assert r.exit_code == 0 and len(recs) == 3
    assert [x["geodesic_error"] is None for x in recs] == [
        x["pair"].endswith("m2") or x["pair"].startswith("m2") for x in recs
    ]
    assert any("m2.vts: no ground-truth file" in x.get("geodesic_error_note", "") for x in recs)


def test_batch_force_recomputes(tmp_path, meshes):
    paths, bank = meshes
    out = tmp_path / "out"
    assert run("batch", "--all-pairs", *paths[:2], "--out", out, "-f", bank, "-k", 30).exit_code == 0
    (out / "m0__m1.txt").write_text("stale\n")
    r = run("batch", "--all-pairs", *paths[:2], "--out", out, "-f", bank, "-k", 30)
    assert "0 matched, 0 failed, 1 already done" in r.output
    r = run("batch", "--all-pairs", *paths[:2], "--out", out, "-f", bank, "-k", 30, "--force")
    assert "1 matched, 0 failed, 0 already done" in r.output
    assert np.loadtxt(out / "m0__m1.txt", dtype=int).shape == (642,)


@pytest.mark.slow
def test_batch_on_a_dask_cluster(tmp_path, meshes):
    distributed = pytest.importorskip("distributed")
    paths, bank = meshes
    out = tmp_path / "out"
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
    ) as cluster:
        assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
        r = run(
            "batch",
            "--all-pairs",
            *paths,
            "--out",
            out,
            "-f",
            bank,
            "-k",
            30,
            "--scheduler",
            cluster.scheduler_address,
        )
        assert r.exit_code == 0, r.output
        assert "3 matched, 0 failed, 0 already done" in r.output
        # the same maps as a local run
        local = tmp_path / "local"
        assert run("batch", "--all-pairs", *paths, "--out", local, "-f", bank, "-k", 30).exit_code == 0
        for name in ("m0__m1.txt", "m0__m2.txt", "m1__m2.txt"):
            assert (out / name).read_text() == (local / name).read_text()
    r = run(
        "batch",
        "--all-pairs",
        *paths,
        "--out",
        tmp_path / "x",
        "-f",
        bank,
        "--scheduler",
        "tcp://127.0.0.1:1",
    )
    assert r.exit_code == 1 and r.output.startswith(
        "sfop: error: --scheduler tcp://127.0.0.1:1: cannot connect"
    )


def test_batch_pair_with_a_missing_mesh_fails_before_any_spectrum(tmp_path, meshes, monkeypatch):
    import sfop.shape

    def forbidden(*args, **kwargs):
        raise AssertionError("an eigensolve ran before the pair's meshes were checked")

    monkeypatch.setattr(sfop.shape, "spectrum", forbidden)
    paths, bank = meshes
    pairs = tmp_path / "pairs.txt"
    pairs.write_text(f"{paths[0]} {tmp_path / 'missing.off'} p\n")
    r = run("batch", pairs, "--out", tmp_path / "out", "-f", bank)
    assert r.exit_code == 1
    rec = summary(tmp_path / "out")[0]
    assert rec["status"] == "failed" and rec["error"] == f"{tmp_path / 'missing.off'}: no such file"


@pytest.mark.slow
def test_batch_takes_the_options_of_match(tmp_path, example_paths):
    """--samples, --no-unflip, --directions forward reach every pair: same maps as sfop match."""
    opts = ["--samples", "700", "--no-unflip", "--directions", "forward"]
    pairs = tmp_path / "pairs.txt"
    pairs.write_text(f"{example_paths[0]} {example_paths[1]} ab\n")
    r = run("batch", pairs, "--out", tmp_path / "out", *opts)
    assert r.exit_code == 0, r.output
    one = tmp_path / "one.txt"
    r = run("match", *example_paths, "-o", one, *opts)
    assert r.exit_code == 0, r.output
    assert one.read_text() == (tmp_path / "out" / "ab.txt").read_text()
    # and the options do change the map (the test would pass trivially otherwise)
    dense = tmp_path / "dense.txt"
    assert run("match", *example_paths, "-o", dense, "--directions", "forward").exit_code == 0
    assert dense.read_text() != one.read_text()


def test_batch_workers_share_the_blas_threads(tmp_path, meshes):
    """With --jobs N each worker's BLAS gets 1/N of the threads the batch may use (one
    when N is the core count), whatever the environment allows each process."""
    from sfop.parallel import blas_threads

    paths, bank = meshes
    jobs = max(2, blas_threads())
    out = tmp_path / "out"
    r = run(
        "batch", "--all-pairs", *paths, "--out", out, "--filters", bank, "-k", 40, "--jobs", jobs, "--quiet"
    )
    assert r.exit_code == 0, r.output
    recs = summary(out)
    assert len(recs) == 3 and {x["blas_threads"] for x in recs} == {max(1, blas_threads() // jobs)}
    # one process: the batch's own threads
    out1 = tmp_path / "out1"
    r = run("batch", "--all-pairs", *paths, "--out", out1, "--filters", bank, "-k", 40, "--quiet")
    assert {x["blas_threads"] for x in summary(out1)} == {blas_threads()}


@pytest.fixture
def unsure_pair(tmp_path):
    """A pair file of two shapes the half turn confuses, both ways: each map is unsure."""
    from test_turned import half_turn_pair

    (Va, Fa), (Vb, Fb), _ = half_turn_pair()
    a, b = write_off(tmp_path / "a.off", Va, Fa), write_off(tmp_path / "b.off", Vb, Fb)
    pairs = tmp_path / "pairs.txt"
    pairs.write_text(f"{a} {b}\n{b} {a}\n")
    return pairs


def test_a_batch_says_each_unsure_map_once_with_its_pair_name(unsure_pair, tmp_path):
    import logging

    r = run("batch", unsure_pair, "--out", tmp_path / "maps", "-k", 60)
    assert r.exit_code == 0, r.output
    lines = r.stderr.splitlines()
    said = [ln.split(":")[1] for ln in lines if ln.startswith("sfop: unsure ")]
    assert said == [" unsure a__b", " unsure b__a"]
    assert not any("-> " in ln and "unsure:" in ln for ln in lines)  # the match's own line: not again
    assert lines.count("sfop: default: spectral sizes above k=60 are clipped to 60") == 1  # not once a pair
    assert not any(isinstance(f, batch.BatchLog) for f in logging.getLogger("sfop").filters)


def test_batch_workers_log_like_the_command(unsure_pair, tmp_path):
    # spawned workers: -q holds for them too, and what they say is prefixed like the command's
    import subprocess
    import sys

    args = [sys.executable, "-m", "sfop_cli.main", "batch", str(unsure_pair), "-k", "60", "--jobs", "2"]
    quiet = subprocess.run([*args, "--out", str(tmp_path / "q"), "-q"], capture_output=True, text=True)
    assert quiet.returncode == 0, quiet.stderr
    # in the order the pairs finished
    assert sorted(ln[: len("sfop: unsure a__b")] for ln in quiet.stderr.splitlines()) == [
        "sfop: unsure a__b",
        "sfop: unsure b__a",
    ]
    loud = subprocess.run([*args, "--out", str(tmp_path / "l")], capture_output=True, text=True)
    lines = loud.stderr.splitlines()
    assert lines and all(ln.startswith("sfop: ") for ln in lines)
    assert sum(ln.startswith("sfop: unsure ") for ln in lines) == 2


def test_the_batch_log_filter_drops_unsure_lines_and_repeated_warnings():
    import logging

    f = batch.BatchLog()

    def rec(msg, level=logging.WARNING, **extra):
        r = logging.LogRecord("sfop", level, __file__, 1, msg, (), None)
        r.__dict__.update(extra)
        return r

    assert not f.filter(rec("a -> b: unsure: torn", sfop_unsure=True))
    assert [f.filter(rec("clipped")), f.filter(rec("clipped")), f.filter(rec("other"))] == [True, False, True]
    assert f.filter(rec("progress", logging.INFO)) and f.filter(rec("progress", logging.INFO))
    assert all(f.filter(rec(f"w{i}")) for i in range(3000)) and len(f.said) <= 1000  # bounded


def test_the_shape_memo_never_evicts_a_shape_of_the_pair_it_serves(monkeypatch):
    # the soak's four "valid" failures: with the memo full, preparing a pair's new target
    # evicted its source, prepared moments before (KeyError on the source's path)
    loads = []
    monkeypatch.setattr(batch, "load_surface", lambda p: loads.append(p) or p)
    monkeypatch.setattr(batch, "prepare_arrays", lambda mesh, **kw: f"prepared {mesh}")
    monkeypatch.setattr(batch, "_WORKER", {})  # this process's own worker state stays as it was
    batch._init_worker(
        {"options": batch.MatchOptions(), "sizes": (30, 10), "cache_dir": None, "log_level": None}
    )
    assert batch._prepared(["a", "b"], keep=2) == ["prepared a", "prepared b"]
    assert batch._prepared(["a", "c"], keep=2) == ["prepared a", "prepared c"]  # b goes, a stays
    assert list(batch._WORKER["shapes"]) == ["a", "c"]
    assert batch._prepared(["c", "b"], keep=2) == ["prepared c", "prepared b"]  # the least recent, a
    assert loads == ["a", "b", "c", "b"]
    assert batch._prepared(["d", "e", "f"], keep=2) == ["prepared d", "prepared e", "prepared f"]
