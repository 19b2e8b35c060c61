"""A batch under concurrency and kills: two runs sharing one cache and one output
folder, and runs killed with SIGKILL then resumed, give the maps of one clean run."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from sfop import cache
from sfop.geometry import icosphere
from sfop.io import read_map, write_off

OPTS = ["--preset", "fast", "-k", "30"]


@pytest.fixture(scope="module")
def shapes(tmp_path_factory):
    """Four small shapes: a sphere stretched and dented differently each time."""
    d = tmp_path_factory.mktemp("shapes")
    V, F = icosphere(3)
    paths = []
    for i in range(4):
        W = V * [1.0 + 0.2 * i, 0.8, 0.6 + 0.1 * i] + 0.05 * np.sin(3 * V[:, [1, 2, 0]] + i)
        path = d / f"s{i}.off"
        write_off(path, W, F)
        paths.append(str(path))
    return paths


def start(shapes, folder):
    """``sfop batch --all-pairs`` into folder/maps with the cache folder/cache, as a process."""
    args = [sys.executable, "-m", "sfop_cli.main", "batch", "--all-pairs", *shapes]
    args += ["--out", str(folder / "maps"), "--cache", str(folder / "cache"), *OPTS, "-q"]
    return subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def maps_of(folder):
    d = folder / "maps"
    return {f: (d / f).read_bytes() for f in sorted(os.listdir(d)) if f.endswith(".txt")}


def assert_cache_valid(folder):
    """Every entry of the cache reads back (a torn or foreign entry would not)."""
    entries = [f for f in os.listdir(folder / "cache") if f.endswith(".npz")]
    assert entries
    for f in entries:
        assert cache.load(str(folder / "cache"), f[: -len(".npz")]) is not None, f


def assert_summary_lines_whole(folder):
    for line in (folder / "maps" / "summary.jsonl").read_text().splitlines():
        json.loads(line)  # a line written by two processes at once would not parse


@pytest.fixture(scope="module")
def reference(shapes, tmp_path_factory):
    """The maps of one uninterrupted run, and how long it took."""
    folder = tmp_path_factory.mktemp("reference")
    t = time.perf_counter()
    p = start(shapes, folder)
    _, err = p.communicate(timeout=900)
    assert p.returncode == 0, err
    maps = maps_of(folder)
    assert len(maps) == 6
    return maps, time.perf_counter() - t


def test_two_batches_on_one_cache_and_output_folder(shapes, reference, tmp_path):
    runs = [start(shapes, tmp_path) for _ in range(2)]
    for p in runs:
        _, err = p.communicate(timeout=900)
        assert p.returncode == 0, err
    assert maps_of(tmp_path) == reference[0]
    assert_cache_valid(tmp_path)
    assert_summary_lines_whole(tmp_path)


def test_a_batch_killed_at_random_moments_then_resumed_gives_the_same_maps(shapes, reference, tmp_path):
    maps, seconds = reference
    rng = np.random.default_rng(7)
    for _ in range(4):  # killed while importing, preparing, matching or writing
        p = start(shapes, tmp_path)
        time.sleep(rng.uniform(0.1, 0.7) * seconds)
        p.send_signal(signal.SIGKILL)
        p.communicate(timeout=60)
        for f in os.listdir(tmp_path / "maps") if (tmp_path / "maps").exists() else []:
            if f.endswith(".txt"):  # a map file is whole or absent, never partial
                read_map(tmp_path / "maps" / f, 642, 642)
    p = start(shapes, tmp_path)
    _, err = p.communicate(timeout=900)
    assert p.returncode == 0, err
    assert maps_of(tmp_path) == maps
    assert_cache_valid(tmp_path)
    assert_summary_lines_whole(tmp_path)
