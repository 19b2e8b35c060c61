"""Schedules fitted by ``sfop fit`` on training pairs, measured on disjoint test pairs
(writes pair lists and landmark files, runs the commands as a user does, prints figures;
not a test).

    python benchmarks/fit.py make --out F [--seed 0] [--train 50] [--landmarks 5]
    python benchmarks/fit.py run --out F --set faust_r|tosca_noniso|faust_a [--jobs 2] [--cache C]

``make`` writes into F:

- ``faust_r_train.txt``: ``--train`` seeded pairs among FAUST_r ``tr_reg_000`` ...
  ``tr_reg_079`` (ground truth); ``faust_r_test.txt``: the 190 pairs among 080 ... 099;
  ``faust_a_test.txt``: the 190 pairs of FAUST_a (the same bodies remeshed anisotropically);
- ``tosca_noniso_train.txt``: the 35 gorilla -> man pairs of TOSCA_r nonIsometric's
  ``bcicp_test_pairs.txt``; ``tosca_noniso_test.txt``: its 60 gorilla -> woman pairs;
  ``landmarks/STEM.txt``: ``--landmarks`` landmarks per TOSCA_r nonIsometric shape (the
  ground-truth rows farthest apart on gorilla 01, the same rows on every shape).

``run`` fits with ``sfop fit`` (FAUST_r and FAUST_a: on FAUST_r train with ground truth;
TOSCA_r: on the gorilla -> man pairs with the landmarks only, from the ``nonisometric``
preset, designs up to 3 times the base's nominal work: ZoomOut to 50 is a small part of a
match), then matches the test pairs with ``sfop batch`` with the base and with the fitted
schedule (TOSCA_r: with the landmarks; once only when the fit kept the base, whose stages
and init the file then holds: the same maps), and prints the mean, median, worst and
pairs above 10 of each, the seconds per pair and the fit's time and memory; written to
``benchmarks/results/fit_SET.json``.
"""

import argparse
import itertools
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402

from sfop.design import Design  # noqa: E402
from sfop.io import read_mesh  # noqa: E402
from sfop.sampling import farthest_point_sampling  # noqa: E402

SETS = {
    # name: (train list, test list, base preset, fit arguments, test batch arguments)
    "faust_r": (
        "faust_r_train.txt",
        "faust_r_test.txt",
        "default",
        ["--gt-dir", "FAUST_r/corres"],
        ["--gt-dir", "FAUST_r/corres"],
    ),
    "faust_a": (
        "faust_r_train.txt",
        "faust_a_test.txt",
        "default",
        ["--gt-dir", "FAUST_r/corres"],
        ["--gt-dir", "FAUST_a/corres"],
    ),
    "tosca_noniso": (
        "tosca_noniso_train.txt",
        "tosca_noniso_test.txt",
        "nonisometric",
        ["--landmarks-dir", "@landmarks", "--max-cost", "3"],
        ["--gt-dir", "TOSCA_r/nonIsometric/corres", "--landmarks-dir", "@landmarks"],
    ),
}


def write_pairs(path, pairs):
    with open(path, "w") as fh:
        fh.writelines(f"{a} {b}\n" for a, b in pairs)


def name(folder, i):
    return os.path.join(folder, f"tr_reg_{i:03d}.off")


def make(args):
    os.makedirs(args.out, exist_ok=True)
    data = harness.DATA
    fr = os.path.join(harness.require(os.path.join(data, "FAUST_r")), "off")
    rng = np.random.default_rng(args.seed)
    train = set()
    while len(train) < args.train:
        a, b = (int(x) for x in rng.choice(80, 2, replace=False))
        train.add((a, b))
    write_pairs(
        os.path.join(args.out, "faust_r_train.txt"), [(name(fr, a), name(fr, b)) for a, b in sorted(train)]
    )
    test = list(itertools.combinations(range(80, 100), 2))
    write_pairs(os.path.join(args.out, "faust_r_test.txt"), [(name(fr, a), name(fr, b)) for a, b in test])
    fa = os.path.join(data, "FAUST_a", "off")
    if os.path.isdir(fa):
        write_pairs(os.path.join(args.out, "faust_a_test.txt"), [(name(fa, a), name(fa, b)) for a, b in test])
    tn = os.path.join(data, "TOSCA_r", "nonIsometric")
    if os.path.isdir(tn):
        pairs = [ln.split() for ln in open(os.path.join(tn, "bcicp_test_pairs.txt")) if ln.strip()]
        man = [
            (os.path.join(tn, "off", a + ".off"), os.path.join(tn, "off", b + ".off"))
            for a, b in pairs
            if "gorilla" in a and "_man_" in b
        ]
        woman = [
            (os.path.join(tn, "off", a + ".off"), os.path.join(tn, "off", b + ".off"))
            for a, b in pairs
            if "gorilla" in a and "_woman_" in b
        ]
        write_pairs(os.path.join(args.out, "tosca_noniso_train.txt"), man)
        write_pairs(os.path.join(args.out, "tosca_noniso_test.txt"), woman)
        corres = os.path.join(tn, "corres")
        g = np.loadtxt(os.path.join(corres, "8_gorilla_01.vts"), dtype=np.int64) - 1
        V, _ = read_mesh(os.path.join(tn, "off", "8_gorilla_01.off"))
        rows = farthest_point_sampling(V[g], args.landmarks)
        lm = os.path.join(args.out, "landmarks")
        os.makedirs(lm, exist_ok=True)
        for f in sorted(os.listdir(corres)):
            if f.endswith(".vts") and not f.endswith(".sym.vts"):
                v = np.loadtxt(os.path.join(corres, f), dtype=np.int64) - 1
                np.savetxt(os.path.join(lm, f[:-4] + ".txt"), v[rows], fmt="%d")
    print(f"wrote the pair lists and landmarks into {args.out}")


def sfop_cmd(*args):
    """Run the sfop command line as a user does; (seconds, peak memory of the run in MB)."""
    t = time.perf_counter()
    subprocess.run(["sfop", *args], check=True)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    return time.perf_counter() - t, peak


def batch_summary(folder):
    rows = [json.loads(ln) for ln in open(os.path.join(folder, "summary.jsonl"))]
    last = {r["pair"]: r for r in rows if r["status"] == "ok"}
    e = np.array([r["geodesic_error"] for r in last.values()])
    s = np.array([r["seconds"] for r in last.values()])
    return {
        "pairs": int(len(e)),
        "mean": round(float(e.mean()), 3),
        "median": round(float(np.median(e)), 3),
        "max": round(float(e.max()), 3),
        "over_10": int((e > 10).sum()),
        "seconds_per_pair": round(float(s.mean()), 3),
        "median_seconds": round(float(np.median(s)), 3),
    }


def run(args):
    train, test, base, fit_args, test_args = SETS[args.set]

    def fix(a):
        at = {"@landmarks": os.path.join(args.out, "landmarks")}
        return [at.get(x, os.path.join(harness.DATA, x) if "/" in x else x) for x in a]

    cache = ["--cache", args.cache] if args.cache else []
    fitted_on = "faust_r" if args.set == "faust_a" else args.set
    bank = os.path.join(args.out, f"fit_{fitted_on}.json")
    timing = bank + ".time.json"  # the fit command's seconds and peak memory
    if not os.path.exists(bank):
        seconds, peak = sfop_cmd(
            "fit",
            os.path.join(args.out, train),
            *fix(fit_args),
            "-o",
            bank,
            "-p",
            base,
            "--jobs",
            str(args.jobs),
            *cache,
        )
        with open(timing, "w") as fh:
            json.dump({"seconds": round(seconds, 1), "peak_mb": round(peak)}, fh)
    record = json.load(open(bank))["fit"]
    runs = [("base", ["-p", base])]
    if record["fitted"]:  # else the file holds the base's own stages and init: the same maps
        runs.append(("fitted", ["--filters", bank]))
    out = {}
    for name, schedule in runs:
        folder = os.path.join(args.out, f"{args.set}_{name}")
        sfop_cmd(
            "batch",
            os.path.join(args.out, test),
            "--out",
            folder,
            *schedule,
            *fix(test_args),
            "--jobs",
            str(args.jobs),
            "--no-collection-check",
            "-q",
            *cache,
        )
        out[name] = batch_summary(folder)
        print(f"{args.set} {name}: {out[name]}")
    cost = json.load(open(timing)) if os.path.exists(timing) else {}
    label = Design(**record["design"]).label()
    table = harness.Table(
        ["set", "schedule", "train error", "test pairs", "mean", "median", "max", "> 10", "s / pair"]
    )
    for name, summary in out.items():
        train_error = record["train"]["error" if name == "fitted" else "base_error"]
        table.add(
            args.set,
            base if name == "base" else f"fitted: {label}",
            train_error,
            summary["pairs"],
            summary["mean"],
            summary["median"],
            summary["max"],
            summary["over_10"],
            summary["seconds_per_pair"],
        )
    if not record["fitted"]:
        best = record["train"]["best_tried"]
        kept = f"fitted: the base kept (the best tried: {best['design']})"
        table.add(args.set, kept, best["error"], "", "", "", "", "", "")
    meta = harness.stamp("python benchmarks/fit.py " + " ".join(sys.argv[1:]))
    payload = {"meta": meta, "columns": table.columns, "rows": table.rows, "fit": record | cost, "test": out}
    print(f"wrote {harness.write_json('fit_' + args.set, payload)}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("make")
    m.add_argument("--out", required=True)
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--train", type=int, default=50)
    m.add_argument("--landmarks", type=int, default=5)
    r = sub.add_parser("run")
    r.add_argument("--out", required=True)
    r.add_argument("--set", required=True, choices=list(SETS))
    r.add_argument("--jobs", type=int, default=2)
    r.add_argument("--cache", default=None)
    args = ap.parse_args()
    make(args) if args.cmd == "make" else run(args)


if __name__ == "__main__":
    main()
