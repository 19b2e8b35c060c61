"""A long batch with broken and hostile meshes mixed in: does it finish, report each bad
pair once, and keep its memory flat? (prints figures; not a test)

    python benchmarks/soak.py [--pairs 500] [--bad-share 0.1] [--shapes 30] [--out DIR] [--name soak]

Shapes: ``--shapes`` small surfaces (a 642-vertex sphere stretched and dented differently
each time), the repairable meshes of ``tests/bad_meshes`` (matched on their working
copies) and its meshes that must be refused (NaN coordinates, truncated, out-of-range
faces, binary garbage, ...). Pairs: ``--bad-share`` of them have a refused mesh on one
side; the others are drawn among the rest (seeded). One ``sfop.batch.run_batch`` with the
``fast`` preset and k = 30, in this process as ``sfop batch --jobs 1`` runs, with a spectrum
cache; the resident memory (VmRSS) is read after every pair. Printed and written to
``benchmarks/results/NAME.json``: the memory after each tenth of the pairs, the pairs
that failed (each should be a bad pair, once), the seconds, and what the batch's
collection check reported at the end (the pairs share shapes).
"""

import argparse
import json
import logging
import os
import shutil
import sys
import tempfile
import time

import numpy as np

from sfop.batch import Pair, run_batch
from sfop.geometry import icosphere
from sfop.io import write_off
from sfop.options import MatchOptions

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402

BAD = os.path.join(harness.ROOT, "tests", "bad_meshes")


def rss_mib():
    """This process's resident memory (MiB), from /proc."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def make_shapes(folder, n):
    V, F = icosphere(3)
    paths = []
    for i in range(n):
        W = V * [1.0 + 0.02 * i, 0.8 + 0.01 * (i % 7), 0.6 + 0.015 * (i % 11)]
        W = W + 0.04 * np.sin(3 * V[:, [1, 2, 0]] + 0.3 * i)
        path = os.path.join(folder, f"shape{i:03d}.off")
        write_off(path, W, F)
        paths.append(path)
    return paths


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=500)
    ap.add_argument("--bad-share", type=float, default=0.1)
    ap.add_argument("--shapes", type=int, default=30)
    ap.add_argument("--out", default=None, help="working folder (default: a temporary one, removed)")
    ap.add_argument("--name", default="soak")
    args = ap.parse_args()
    # the per-pair warnings (k clipped, unsure) would bury the figures; the batch's summary has them
    logging.getLogger("sfop").setLevel(logging.ERROR)
    meta = harness.stamp("python benchmarks/soak.py " + " ".join(sys.argv[1:]))
    work = args.out or tempfile.mkdtemp(prefix="sfop-soak-")
    os.makedirs(os.path.join(work, "shapes"), exist_ok=True)
    with open(os.path.join(BAD, "expected.json")) as fh:
        expected = json.load(fh)
    refused = [os.path.join(BAD, f) for f, e in sorted(expected.items()) if e["outcome"] == "error"]
    repairable = [os.path.join(BAD, f) for f, e in sorted(expected.items()) if e["outcome"] == "map"]
    good = make_shapes(os.path.join(work, "shapes"), args.shapes) + repairable
    rng = np.random.default_rng(0)
    n_bad = int(round(args.bad_share * args.pairs))
    pairs, names = [], set()
    while len(pairs) < args.pairs:
        bad = len(pairs) < n_bad
        a = refused[rng.integers(len(refused))] if bad else good[rng.integers(len(good))]
        b = good[rng.integers(len(good))]
        if bad and rng.integers(2):
            a, b = b, a
        p = Pair(a, b, f"{os.path.basename(a)[:-4]}__{os.path.basename(b)[:-4]}")
        if a != b and p.name not in names:
            names.add(p.name)
            pairs.append(p)
    order = rng.permutation(len(pairs))
    pairs = [pairs[i] for i in order]
    bad_names = {p.name for p in pairs if p.source in refused or p.target in refused}
    memory = []

    def progress(done, total, failures, eta):
        memory.append(rss_mib())

    t = time.perf_counter()
    records, _ = run_batch(
        pairs,
        os.path.join(work, "maps"),
        MatchOptions(filters="fast", k=30),
        cache_dir=os.path.join(work, "cache"),
        progress=progress,
    )
    seconds = time.perf_counter() - t
    failed = [r["pair"] for r in records if r["status"] == "failed"]
    matched = [r for r in records if r["status"] in ("ok", "failed")]
    checked = {s: sum(r["status"] == s for r in records) for s in ("doubted", "undecided")}
    table = harness.Table(["pairs done", "resident memory (MiB)"])
    for i in range(0, len(memory), max(1, len(memory) // 10)):
        table.add(i + 1, round(memory[i], 1))
    table.add(len(memory), round(memory[-1], 1))
    table.write(args.name, meta)
    print(
        f"{len(matched)} pair records for {len(pairs)} pairs, {len(failed)} failed "
        f"({len(set(failed))} distinct; {len(bad_names)} bad pairs; failed and not bad: "
        f"{len(set(failed) - bad_names)}; bad and not failed: {len(bad_names - set(failed))}); "
        f"{seconds:.0f} s, {seconds / len(pairs):.2f} s a pair; memory {memory[0]:.0f} -> "
        f"{max(memory):.0f} MiB at most, {memory[-1]:.0f} at the end; the collection check: "
        f"{checked['doubted']} maps doubted, {checked['undecided']} shapes undecided"
    )
    for r in records:
        if r["status"] == "failed" and r["pair"] not in bad_names:
            print(f"failed, not a refused mesh: {r['pair']}: {r['error']}")
    if args.out is None:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
