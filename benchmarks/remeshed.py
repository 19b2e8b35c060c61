"""Cross-discretization accuracy: FAUST bodies meshed another way, matched to FAUST_r.

    python benchmarks/remeshed.py --policies iso qes mc dense --pairs 10 --jobs 2

Each pair is a remeshed pose (``FAUST_remeshed/POLICY/tr_reg_POLICY_NNN.ply``) matched to
another pose of FAUST_r (``FAUST_r/off/tr_reg_MMM.off``), seeded and fixed. Ground truth
through the template labels (``X.txt``, 0-based template vertex per vertex) and FAUST_r's
``sampleID.vts``: vertex i of the remeshed shape, labelled t, corresponds to vertex
``Y.vts[k] - 1`` of FAUST_r shape Y where ``sampleID[k] - 1 == t``. The error is the
mean geodesic error x100 on the FAUST_r target (heat-method geodesics, sqrt-area), as
in ``benchmarks/accuracy.py``. Seconds are the whole ``sfop.match`` (both spectra
included), one BLAS thread per process.
"""

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import sfop  # noqa: E402
from sfop.evaluate import geodesic_error  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
DATA = os.path.join(HERE, "..", "..", "shared", "data")
POSES = [f"{i:03d}" for i in range(80, 100)]


def pairs_for(policy, n, seed):
    """n fixed (source pose, target pose) pairs with different poses, for one policy."""
    rng = np.random.default_rng([seed, sum(map(ord, policy))])
    out = []
    while len(out) < n:
        p, q = rng.choice(POSES, 2, replace=False)
        if (p, q) not in out:
            out.append((str(p), str(q)))
    return out


def ground_truth(data, policy, p, q):
    """(idx on the remeshed source, idx on the FAUST_r target) from the template labels."""
    labels = np.loadtxt(
        os.path.join(data, "FAUST_remeshed", policy, f"tr_reg_{policy}_{p}.txt"), dtype=np.int64
    )
    corres = os.path.join(data, "FAUST_r", "corres")
    sample = sfop.read_ground_truth(os.path.join(corres, "sampleID.vts"))[:, 0]  # row k -> template vertex
    yk = sfop.read_ground_truth(os.path.join(corres, f"tr_reg_{q}.vts"))[:, 0]  # row k -> vertex of Y
    row_of = np.full(max(sample.max(), labels.max()) + 1, -1)
    row_of[sample] = np.arange(len(sample))
    rows = row_of[labels]
    ia = np.flatnonzero(rows >= 0)
    return ia, yk[rows[ia]]


def run_pair(job):
    data, policy, p, q, preset, laplacian = job
    src = os.path.join(data, "FAUST_remeshed", policy, f"tr_reg_{policy}_{p}.ply")
    tgt = os.path.join(data, "FAUST_r", "off", f"tr_reg_{q}.off")
    t = time.perf_counter()
    res = sfop.match(src, tgt, preset, laplacian=laplacian)
    sec = time.perf_counter() - t
    ia, ib = ground_truth(data, policy, p, q)
    Vb, Fb = sfop.read_mesh(tgt)
    err = 100 * geodesic_error(res.p2p, Vb, Fb, ia, ib).mean
    return policy, p, q, len(res.p2p), err, sec


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=DATA)
    ap.add_argument("--policies", nargs="+", default=["iso", "qes", "mc", "dense"])
    ap.add_argument("--pairs", type=int, default=10, help="pairs per policy")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preset", default="default")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument(
        "--laplacian", default="auto", help="operator of both shapes (see sfop match --laplacian)"
    )
    args = ap.parse_args()
    jobs = [
        (args.data, pol, p, q, args.preset, args.laplacian)
        for pol in args.policies
        for p, q in pairs_for(pol, args.pairs, args.seed)
    ]
    print(
        f"# {time.strftime('%Y-%m-%d')}, preset {args.preset}, laplacian {args.laplacian}, seed {args.seed}, "
        f"{len(jobs)} pairs"
    )
    print("| policy | source -> target | vertices | error | s |")
    print("|---|---|---|---|---|")
    if args.jobs > 1:
        import multiprocessing

        results = multiprocessing.get_context("spawn").Pool(args.jobs).imap(run_pair, jobs)
    else:
        results = map(run_pair, jobs)
    per = {}
    for pol, p, q, n, err, sec in results:
        print(f"| {pol} | {p} -> {q} | {n} | {err:.2f} | {sec:.1f} |", flush=True)
        per.setdefault(pol, []).append((err, sec))
    print("\n| policy | pairs | mean | median | pairs > 10 | s / pair |")
    print("|---|---|---|---|---|---|")
    for pol, rows in per.items():
        e, s = np.array(rows).T
        print(
            f"| {pol} | {len(e)} | {e.mean():.2f} | {np.median(e):.2f} | {100 * (e > 10).mean():.0f}% "
            f"| {s.mean():.1f} |"
        )


if __name__ == "__main__":
    main()
