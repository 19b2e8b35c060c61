"""`sfop batch` on the 190 FAUST_r test pairs (prints figures; not a test).

Every unordered pair of tr_reg_080 ... tr_reg_099 through the real command line,
`sfop batch --jobs 2 --gt-dir corres`, twice: with an empty spectral cache (cold:
each of the 20 shapes is decomposed once, by whichever process needs it first)
and again into a fresh output folder with the cache filled (warm). Prints the
wall time of each run, the seconds per pair and the mean geodesic error from
the batch summary, and how many maps the batch's collection check doubted (the 190
pairs are a collection of 20 shapes).

    python benchmarks/batch_faust.py [--data ../shared/data] [--jobs 2] [--cache DIR] [--warm-only] [--no-gt]
                                     [--preset NAME] [--keep DIR]

With --gt-dir each pair also pays for its geodesic evaluation (heat method from
the 5,000 ground-truth points); --no-gt times the matching alone.
"""

import argparse
import itertools
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402


def run(pairs_file, out, cache, corres, jobs, preset="default"):
    t = time.perf_counter()
    gt = ["--gt-dir", corres] if corres else []
    proc = subprocess.run(
        [
            "sfop",
            "batch",
            pairs_file,
            "--out",
            out,
            "--cache",
            cache,
            "--jobs",
            str(jobs),
            "--preset",
            preset,
            "-q",
        ]
        + gt,
        capture_output=True,
        text=True,
    )
    wall = time.perf_counter() - t
    with open(os.path.join(out, "summary.jsonl")) as fh:
        recs = [json.loads(ln) for ln in fh]
    ok = [r for r in recs if r["status"] == "ok"]
    failed = sum(r["status"] == "failed" for r in recs)
    doubted = sum(r["status"] == "doubted" for r in recs)
    errs = [r["geodesic_error"] for r in ok if r.get("geodesic_error") is not None]
    mean = sum(errs) / len(errs) if errs else None
    return wall, len(ok), failed, doubted, mean, proc.returncode


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=harness.DATA)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", default=None, help="cache folder (default: a new temporary one)")
    ap.add_argument("--warm-only", action="store_true", help="skip the cold run (cache already filled)")
    ap.add_argument(
        "--no-gt",
        action="store_true",
        help="time the matching only (no --gt-dir: no geodesic error per pair)",
    )
    ap.add_argument("--preset", default="default", help="filter preset for every pair")
    ap.add_argument("--name", default="batch_faust", help="results file name")
    ap.add_argument("--keep", default=None, help="copy the last run's output folder here")
    args = ap.parse_args()
    root = os.path.join(args.data, "FAUST_r")
    if not os.path.isdir(root):
        sys.exit(f"no FAUST_r under {args.data}")
    tmp = tempfile.mkdtemp()
    cache = args.cache or os.path.join(tmp, "cache")
    names = [f"tr_reg_{i:03d}" for i in range(80, 100)]
    pairs = os.path.join(tmp, "pairs.txt")
    with open(pairs, "w") as fh:
        for a, b in itertools.combinations(names, 2):
            fh.write(f"{os.path.join(root, 'off', a + '.off')} {os.path.join(root, 'off', b + '.off')}\n")
    print(
        f"# {time.strftime('%Y-%m-%d')}, 190 pairs, --jobs {args.jobs}, --preset {args.preset}, "
        "as a user runs it (no thread variables set)"
    )
    meta = harness.stamp("python benchmarks/batch_faust.py " + " ".join(sys.argv[1:]))
    table = harness.Table(["run", "wall s", "s / pair", "matched", "failed", "doubted", "mean error x100"])
    for label in ["warm"] if args.warm_only else ["cold", "warm"]:
        out = os.path.join(tmp, "out_" + label)
        wall, ok, bad, doubted, err, rc = run(
            pairs,
            out,
            cache,
            None if args.no_gt else os.path.join(root, "corres"),
            args.jobs,
            args.preset,
        )
        err = "-" if err is None else f"{err:.2f}"
        label = f"{label} cache{'' if args.no_gt else ', with --gt-dir'}, --preset {args.preset}"
        table.add(label, f"{wall:.0f}", f"{wall / 190:.2f}", ok, bad, doubted, err)
    if args.keep:
        shutil.rmtree(args.keep, ignore_errors=True)
        shutil.copytree(out, args.keep)
    table.write(args.name, meta)


if __name__ == "__main__":
    main()
