import os

import numpy as np
import pytest
from click.testing import CliRunner

from sfop.errors import InputError, SpectrumError
from sfop.parallel import blas_threads, can_fork, fork_map, jobs_count, parallel_map

needs_fork = pytest.mark.skipif(not can_fork(), reason="no fork start method here")


def _where(x):
    """(item, process id, BLAS threads) of the process that ran it."""
    return x, os.getpid(), blas_threads()


def _die_on_two(x):
    if x == 2:
        os._exit(3)
    return x


def _raise_on_two(x):
    if x == 2:
        raise InputError(f"item {x} is bad")
    return x


def test_jobs_count_checks_and_caps():
    assert jobs_count(4, 2) == 2
    assert jobs_count(1, 5) == 1
    assert jobs_count(3, 0) == 1
    assert jobs_count("auto", 100) == blas_threads()
    for bad in (0, -1, "2", True, 1.5):
        with pytest.raises(InputError, match="jobs must be 'auto' or an integer >= 1"):
            jobs_count(bad, 2)


@needs_fork
def test_first_item_here_the_others_in_workers_with_their_share_of_threads():
    threads = blas_threads()
    out = parallel_map(_where, [0, 1], 2)
    assert [x for x, _, _ in out] == [0, 1]
    assert out[0][1] == os.getpid() and out[1][1] != os.getpid()
    assert out[0][2] == out[1][2] == max(1, threads // 2)
    assert blas_threads() == threads  # this process's limit is restored
    # more items than jobs: all in the workers, in order
    out = parallel_map(_where, list(range(5)), 2)
    assert [x for x, _, _ in out] == list(range(5))
    assert all(pid != os.getpid() for _, pid, _ in out)


@needs_fork
def test_worker_errors_reach_the_caller():
    with pytest.raises(InputError, match="^item 2 is bad$"):
        parallel_map(_raise_on_two, [1, 2], 2)
    with pytest.raises(SpectrumError, match="^two.ob: the process preparing it ended unexpectedly"):
        parallel_map(_die_on_two, [1, 2], 2, what=["one.ob", "two.ob"])


@needs_fork
def test_fork_map_deals_items_round_robin_and_keeps_their_order():
    here = os.getpid()
    offset = np.arange(3)  # a closure over an array: nothing is pickled but the results
    for jobs in (2, 3, 5):
        out = fork_map(lambda x: (x + offset[x % 3], os.getpid()), range(7), jobs)
        assert [v for v, _ in out] == [x + x % 3 for x in range(7)]
        # item i ran in process i % jobs (0: this one), the others in one child each
        pids = [pid for _, pid in out]
        assert [pid == here for pid in pids] == [i % jobs == 0 for i in range(7)]
        assert len(set(pids)) == min(jobs, 7)
        assert all(pids[i] == pids[i % jobs] for i in range(7))
    assert fork_map(lambda x: os.getpid(), range(3), 1) == [here] * 3
    assert fork_map(lambda x: x, [], 2) == []


@needs_fork
def test_fork_map_raises_a_childs_error_and_redoes_a_dead_childs_share(caplog, monkeypatch):
    import logging

    here = os.getpid()
    with pytest.raises(InputError, match="^item 1 is bad$"):  # the child's first item
        fork_map(_raise_on_odd_in_child(here), range(4), 2)

    def die_in_child(x):
        if os.getpid() != here:
            os._exit(3)
        return 10 * x

    monkeypatch.setattr(logging.getLogger("sfop"), "propagate", True)
    caplog.set_level(logging.WARNING, logger="sfop")  # a CLI test may have left it at ERROR
    assert fork_map(die_in_child, range(5), 2) == [0, 10, 20, 30, 40]
    assert "a worker process ended unexpectedly (out of memory?); its 2 tasks run here" in caplog.text


def _raise_on_odd_in_child(here):
    def fn(x):
        if x % 2 and os.getpid() != here:
            raise InputError(f"item {x} is bad")
        return x

    return fn


def test_one_job_runs_here():
    out = parallel_map(_where, [0, 1, 2], 1)
    assert all(pid == os.getpid() for _, pid, _ in out)


@needs_fork
def test_prepare_all_in_processes_equals_one_after_the_other(example_paths, tmp_path, monkeypatch):
    import sfop.shape as shape_mod
    from sfop.geometry import icosphere

    surfaces = [shape_mod.load_surface(p) for p in example_paths]
    surfaces.append(shape_mod.load_surface(icosphere(3), name="sphere"))
    alone = shape_mod.prepare_all(surfaces, jobs=1, k=30)
    together = shape_mod.prepare_all(surfaces, jobs=2, k=30, cache_dir=str(tmp_path))
    for s, t in zip(alone, together, strict=True):
        assert t.name == s.name
        np.testing.assert_allclose(t.spectrum.evals, s.spectrum.evals, rtol=1e-8, atol=1e-9)
        # the same eigenvectors up to sign (the eigenvalues here are simple or in
        # the sphere's exact multiplets, whose bases the fixed start vector fixes)
        dots = np.einsum("ij,i,ij->j", t.spectrum.evecs, s.spectrum.mass, s.spectrum.evecs)
        np.testing.assert_allclose(np.abs(dots), 1, atol=1e-6)
        np.testing.assert_array_equal(t.samples, s.samples)
        np.testing.assert_allclose(np.abs(t.descriptors), np.abs(s.descriptors), rtol=1e-6, atol=1e-9)
    assert len(os.listdir(tmp_path)) == 3  # the workers wrote the cache entries
    # cache hits are read here, without any process
    seen = []
    monkeypatch.setattr(shape_mod, "parallel_map", lambda fn, items, jobs, what: seen.append(items) or [])
    again = shape_mod.prepare_all(surfaces, jobs=2, k=30, cache_dir=str(tmp_path))
    assert seen == [[]]
    np.testing.assert_array_equal(again[0].spectrum.evecs, together[0].spectrum.evecs)


@needs_fork
def test_prepare_all_reports_the_failing_mesh(example_paths):
    import sfop.shape as shape_mod

    small = shape_mod.load_surface((np.eye(3), np.array([[0, 1, 2]])), name="tiny.off")
    with pytest.raises(InputError, match="^tiny.off: mesh too small for k=30"):
        shape_mod.prepare_all([shape_mod.load_surface(example_paths[0]), small], jobs=2, k=30)


def test_cli_jobs_option(tmp_path, example_paths):
    from sfop_cli.main import main

    r = CliRunner().invoke(main, ["prepare", *example_paths, "--cache", str(tmp_path), "--jobs", "0"])
    assert r.exit_code == 2
    assert "Invalid value for '-j' / '--jobs': expected 'auto' or an integer >= 1, got '0'" in r.output
    r = CliRunner().invoke(main, ["prepare", *example_paths, "--cache", str(tmp_path / "c"), "-j", "2", "-v"])
    assert r.exit_code == 0, r.output
    assert len(os.listdir(tmp_path / "c")) == 2
    assert r.output.count(" s\n") >= 2 and all(p in r.output for p in example_paths)
