"""A collection matched and checked: ``sfop batch --all-pairs`` with and without ``--consistent``.

    python benchmarks/collection.py --policies mixed mixedend --shapes 11 --jobs 2 [--cache DIR]

For each policy, ``--shapes`` poses of ``FAUST_remeshed/POLICY`` (seeded) are matched
every pair with the command a user runs (``sfop batch --all-pairs ... --out OUT``, in a
subprocess, its wall-clock seconds); then, on a copy of OUT, ``sfop batch ... --consistent``
(the maps exist, so only the check runs). Both sets of maps are scored against the
template labels (mean geodesic error x100 on the target's working mesh, as in
``benchmarks/remeshed.py``). Printed per policy and run: mean, median, worst pair, pairs
above 10 and at most 5 (for the plain batch, with how many of each its summary marks
unsure: the pair's own doubts and the collection check's), maps replaced, seconds.
Writes ``benchmarks/results/NAME.json`` (default ``collection``). A policy may be a
folder made by ``benchmarks/variants.py`` (``--data`` then points at its parent), or a set
in FAUST_r's layout (``off/`` and ``corres/`` with ``.vts`` rows: ``FAUST_a``, or
``variants.py --kinds aniso_r``): every shape of it (or ``--shapes`` of them), the
errors from the batch's own ``--gt-dir`` evaluation (each replaced map evaluated again).
Each record also holds the median and slowest pair's seconds.

    python benchmarks/collection.py --policies FAUST_a --shapes 20 --cache C --name collection_faust_a
"""

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time

import numpy as np

import sfop
from sfop.repair import repair_mesh

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402
import remeshed  # noqa: E402


def vts_set(data, policy):
    """(off folder, corres folder) of a set in FAUST_r's layout under ``data``; None."""
    root = os.path.join(data, policy)
    off, corres = os.path.join(root, "off"), os.path.join(root, "corres")
    return (off, corres) if os.path.isdir(off) and os.path.isdir(corres) else None


def vts_errors(records):
    """pair name -> geodesic error of the batch's own evaluation (replacements last)."""
    res = {r["pair"]: r["geodesic_error"] for r in records if r["status"] == "ok"}
    res.update({r["pair"]: r["geodesic_error"] for r in records if r["status"] == "replaced"})
    if None in res.values():
        bad = next(r for r in records if r.get("geodesic_error_note"))
        raise SystemExit(f"no ground-truth error: {bad['geodesic_error_note']}")
    return res


def poses_for(policy, n, seed):
    rng = np.random.default_rng([seed, sum(map(ord, policy))])
    return sorted(str(p) for p in rng.choice(remeshed.POSES, n, replace=False))


def sfop_batch(paths, out, jobs, cache, extra=()):
    """``sfop batch --all-pairs`` as a user runs it: (seconds, summary records)."""
    cmd = ["sfop", "batch", "--all-pairs", *paths, "--out", out, "--jobs", str(jobs), "--quiet", *extra]
    if cache:
        cmd += ["--cache", cache]
    t = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True)
    sec = time.perf_counter() - t
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(cmd[:3])} failed: {r.stderr.strip()[-500:]}")
    with open(os.path.join(out, "summary.jsonl")) as fh:
        return sec, [json.loads(ln) for ln in fh]


def errors(data, policy, poses, out, errs):
    """pair name -> mean geodesic error x100 of every map in OUT."""
    res = {}
    for i, a in enumerate(poses):
        for b in poses[i + 1 :]:
            name = f"tr_reg_{policy}_{a}__tr_reg_{policy}_{b}"
            p2p = sfop.read_map(os.path.join(out, name + ".txt"))
            tgt = remeshed.mesh_path(data, policy, b)
            V, F, rep = repair_mesh(*sfop.read_mesh(tgt), name=tgt)
            ia, ib = remeshed.correspondences(data, policy, a, policy, b)
            res[name] = errs.error(rep.nearest[p2p], tgt, V, F, ia, rep.nearest[ib])
    return res


def describe(errs, seconds, replaced, unsure=None):
    """Figures of one run; ``unsure``: pair name -> marked unsure (the doubt counts)."""
    e = np.array(list(errs.values()))
    worst = max(errs, key=errs.get)
    marked = np.array([bool(unsure and unsure.get(n)) for n in errs])
    return {
        "above_10_marked": int((marked & (e > 10)).sum()),
        "at_most_5": int((e <= 5).sum()),
        "at_most_5_marked": int((marked & (e <= 5)).sum()),
        "mean": round(float(e.mean()), 3),
        "median": round(float(np.median(e)), 3),
        "above_10": int((e > 10).sum()),
        "worst": worst,
        "worst_error": round(float(errs[worst]), 2),
        "replaced": replaced,
        "seconds": round(seconds, 1),
        "pairs": len(e),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=harness.DATA)
    ap.add_argument("--policies", nargs="+", default=["mixed", "mixedend"])
    ap.add_argument("--shapes", type=int, default=11)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", default=None)
    ap.add_argument("--name", default="collection")
    ap.add_argument("--keep", default=None, help="keep the maps in KEEP/POLICY/{plain,checked}")
    args = ap.parse_args()
    meta = harness.stamp("python benchmarks/collection.py " + " ".join(sys.argv[1:]))
    table = harness.Table(
        [
            "set",
            "run",
            "pairs",
            "mean",
            "median",
            "> 10 (marked)",
            "<= 5 (marked)",
            "worst pair",
            "replaced",
            "seconds",
        ]
    )
    records = []
    for policy in args.policies:
        vts = vts_set(args.data, policy)
        extra = []
        if vts is not None:
            stems = sorted(f[: -len(".off")] for f in os.listdir(vts[0]) if f.endswith(".off"))
            rng = np.random.default_rng([args.seed, sum(map(ord, policy))])
            n = min(args.shapes, len(stems))
            poses = stems if n == len(stems) else sorted(rng.choice(stems, n, replace=False).tolist())
            paths = [os.path.join(vts[0], p + ".off") for p in poses]
            extra = ["--gt-dir", vts[1]]
        else:
            poses = poses_for(policy, args.shapes, args.seed)
            paths = [remeshed.mesh_path(args.data, policy, p) for p in poses]
        for p in paths:
            harness.require(p)
        errs = harness.Errors(keep=args.shapes)
        with tempfile.TemporaryDirectory() as tmp:
            root = os.path.join(args.keep, policy) if args.keep else tmp
            plain, checked = os.path.join(root, "plain"), os.path.join(root, "checked")
            if args.keep:
                shutil.rmtree(root, ignore_errors=True)
            sec, first = sfop_batch(paths, plain, args.jobs, args.cache, extra)
            # marked: by the pair's own contest, or by the batch's collection check
            unsure = {r["pair"]: bool(r.get("unsure")) for r in first if r["status"] == "ok"}
            for r in first:
                if r["status"] == "doubted":
                    unsure[r["pair"]] = True
            shutil.copytree(plain, checked)
            sec_c, recs = sfop_batch(paths, checked, args.jobs, args.cache, [*extra, "--consistent"])
            if vts is not None:
                before, after = vts_errors(first), vts_errors(first + recs)
            else:
                before = errors(args.data, policy, poses, plain, errs)
                after = errors(args.data, policy, poses, checked, errs)
            pair_seconds = [r["seconds"] for r in first if r["status"] == "ok"]
        rep = [r for r in recs if r["status"] == "replaced"]
        undecided = [os.path.basename(r["shape"] or "") for r in recs if r["status"] == "undecided"]
        for run, e, s, n in (("batch", before, sec, 0), ("--consistent", after, sec_c, len(rep))):
            d = describe(e, s, n, unsure if run == "batch" else None)
            worst = d["worst"].replace(f"tr_reg_{policy}_", "")
            table.add(
                policy,
                run,
                d["pairs"],
                d["mean"],
                d["median"],
                f"{d['above_10']} ({d['above_10_marked']})" if run == "batch" else d["above_10"],
                f"{d['at_most_5']} ({d['at_most_5_marked']})" if run == "batch" else d["at_most_5"],
                f"{worst} {d['worst_error']}",
                n,
                d["seconds"],
            )
            records.append(dict(d, set=policy, run=run, poses=poses, undecided=undecided))
        slow = max((r for r in first if r["status"] == "ok"), key=lambda r: r["seconds"])
        records[-2].update(
            pair_seconds_median=round(float(np.median(pair_seconds)), 2),
            pair_seconds_max=round(float(max(pair_seconds)), 2),
            slowest_pair=slow["pair"],
        )
        for r in rep:
            print(
                f"{policy}: replaced {r['pair']}: {before[r['pair']]:.2f} -> "
                f"{after[r['pair']]:.2f} ({r['reason']})",
                file=sys.stderr,
                flush=True,
            )
        for name in sorted(before, key=before.get, reverse=True)[:5]:
            print(f"{policy}: {name}: {before[name]:.2f} -> {after[name]:.2f}", file=sys.stderr, flush=True)
    table.write(args.name, dict(meta, runs=records))


if __name__ == "__main__":
    main()
