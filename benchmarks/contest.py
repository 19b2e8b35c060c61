"""Every hypothesis of the contest, recorded with its true error (prints figures; not a test).

    python benchmarks/contest.py --sets faust iso qes mc dense tosca_noniso --every 6 --jobs 2 \
        --out /tmp/contest

For each pair, ``sfop.match`` (default preset) runs on prepared shapes; every refined
hypothesis (``MatchResult.hypotheses``) is scored against the ground truth (mean geodesic
error x100 on the target, heat-method geodesics, as in ``benchmarks/accuracy.py``).
Printed: per pair the errors and scores of the hypotheses, the chosen one marked; per set
how often the chosen hypothesis is the best one and what the misses cost (chosen error
minus best error). With ``--out``, one ``.pkl`` per pair keeps the hypotheses' maps
(working-mesh indices) and every flip correction tried (its input's and each trial's
scores and true errors), so that other scores and thresholds can be tried on them
offline without matching again; a run with ``--out`` resumes where it stopped.
The thresholds in ``sfop/constants.py`` (``SUSPECT_*``, ``FLIP_DIRICHLET``,
``UNSURE_MARGIN``) were chosen on such a record (docs/benchmarks.md).

Sets: ``faust`` (the 190 FAUST_r test pairs, lower -> higher), ``tosca_iso``,
``tosca_noniso`` (TOSCA_r bcicp_test_pairs.txt), and the FAUST_remeshed policies
``iso qes mc dense`` (a remeshed pose -> another FAUST_r pose, the pairs of
``benchmarks/remeshed.py``), and ``mixed mixedend`` (a pose -> another pose of the same
policy, remeshed.py's ``within`` pairs). ``--every N`` keeps every N-th pair of the FAUST_r and
TOSCA_r lists (``SET:N`` sets it for one set); the remeshed sets take ``--pairs`` pairs each.
"""

import argparse
import os
import pickle
import sys
import time

import numpy as np  # noqa: E402

import sfop  # noqa: E402
import sfop.symmetry  # noqa: E402
from sfop.repair import repair_mesh  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import accuracy  # noqa: E402
import harness  # noqa: E402
import remeshed  # noqa: E402

POLICIES = ("iso", "qes", "mc", "dense")  # a remeshed pose -> another FAUST_r pose
# a pose -> another pose of the same policy (ends, front_ends: benchmarks/variants.py)
WITHIN = ("mixed", "mixedend", "ends", "front_ends")


def jobs_for(data, sets, every, pairs):
    """(set, source path, target path, source name, target name) per pair."""
    out = []
    for s in sets:
        s, _, step = s.partition(":")  # "tosca_iso:6": every 6th pair of that set
        step = int(step) if step else every
        if s in POLICIES or s in WITHIN:
            kind, pb = ("to_faust", "faust") if s in POLICIES else ("within", s)
            for p, q in remeshed.pairs_for(s, pairs, 0, kind):
                out.append((s, remeshed.mesh_path(data, s, p), remeshed.mesh_path(data, pb, q), p, q))
        else:
            off, _, prs = accuracy.dataset(s)
            for a, b in prs[::step]:
                out.append((s, os.path.join(off, a + ".off"), os.path.join(off, b + ".off"), a, b))
    return out


def truth(data, job):
    """(ia, ib): ground-truth vertex pairs (input vertices) of one job."""
    s, src, tgt, a, b = job
    if s in POLICIES:
        return remeshed.ground_truth(data, s, a, b)
    if s in WITHIN:
        return remeshed.correspondences(data, s, a, s, b)
    corres = os.path.join(os.path.dirname(os.path.dirname(src)), "corres")
    ia = sfop.read_ground_truth(os.path.join(corres, a + ".vts"))[:, 0]
    ib = sfop.read_ground_truth(os.path.join(corres, b + ".vts"))[:, 0]
    return ia, ib


_MESHES = {}


def errors_of(maps, tgt, ia, ib):
    """Mean geodesic error x100 of each (n_a,) map onto mesh ``tgt`` (input vertices).

    On the target's working mesh (welded, small components left out, as in
    ``benchmarks/remeshed.py``), through :class:`harness.Errors` (the library's
    geodesic_error, distances from each ground-truth point solved once per target and
    process; the jobs come sorted by target).
    """
    if tgt not in _MESHES:
        _MESHES.clear()
        _MESHES[tgt] = repair_mesh(*sfop.read_mesh(tgt), name=tgt)
    V, F, rep = _MESHES[tgt]
    near = rep.nearest
    return np.array([_ERRORS.error(near[p2p], tgt, V, F, ia, near[ib]) for p2p in maps])


_ERRORS = harness.Errors()
_FLIPS = []


def _recording(correct_flips):
    """correct_flips, keeping each FlipCorrection and its input map in _FLIPS."""

    def wrapped(shape_a, shape_b, p2p, *args, **kwargs):
        fix = correct_flips(shape_a, shape_b, p2p, *args, **kwargs)
        if fix.trials:
            _FLIPS.append((p2p, fix))
        return fix

    return wrapped


# in every process (spawned workers import this module again): record the flip corrections
sfop.symmetry.correct_flips = _recording(sfop.symmetry.correct_flips)


def run_job(args):
    data, cache, job, out = args
    s, src, tgt, a, b = job
    A = sfop.prepare(src, cache_dir=cache)
    B = sfop.prepare(tgt, cache_dir=cache)
    _FLIPS.clear()
    t = time.perf_counter()
    res = sfop.match(A, B)
    sec = time.perf_counter() - t
    hyps = res.hypotheses
    maps = [A.repair.pull_map(h.p2p, B.repair) for h in hyps] + [res.p2p]
    # flip corrections tried on the way: their input map and each refined candidate
    flip_maps = [m for p2p, fix in _FLIPS for m in [p2p] + [t.p2p for t in fix.trials if not t.stopped]]
    maps += [A.repair.pull_map(m, B.repair) for m in flip_maps]
    ia, ib = truth(data, job)
    errs = errors_of(maps, tgt, ia, ib)
    flips, i = [], len(hyps) + 1
    for _, fix in _FLIPS:
        full = [t for t in fix.trials if not t.stopped]
        trials = [
            dict(
                side=t.side,
                share=t.mirrored_share,
                dirichlet=t.score.dirichlet,
                coverage=t.score.coverage,
                error=errs[i + 1 + j],
            )
            for j, t in enumerate(full)
        ]
        stopped = [t for t in fix.trials if t.stopped]
        trials += [dict(side=t.side, stopped=True, dirichlet=t.score.dirichlet) for t in stopped]
        flips.append(
            dict(
                share=fix.mirrored_share,
                dirichlet=fix.score.dirichlet,
                coverage=fix.score.coverage,
                error=errs[i],
                corrected_with=fix.corrected_with,
                trials=trials,
            )
        )
        i += 1 + len(full)
    errs = errs[: len(hyps) + 1]
    chosen = hyps.index(res.winner)
    rec = dict(
        set=s,
        source=a,
        target=b,
        seconds=sec,
        chosen=chosen,
        errors=errs[:-1],
        directions=np.array([h.direction for h in hyps]),
        flipped=np.array([h.flipped for h in hyps]),
        unsure=list(res.unsure),
        stretch=np.array([h.stretch for h in hyps]),
        dirichlet=np.array([h.quality.dirichlet for h in hyps]),
        coverage=np.array([h.quality.coverage for h in hyps]),
        flips=flips,
    )
    if out:
        with open(os.path.join(out, f"{s}_{a}_{b}.pkl"), "wb") as fh:
            pickle.dump(dict(rec, src=src, tgt=tgt, maps=np.array([h.p2p for h in hyps])), fh)
    return rec


def summary(records):
    by = {}
    for r in records:
        by.setdefault(r["set"], []).append(r)
    print(
        "\n| set | pairs | hypotheses | chosen = best | chosen error | best error | misses cost (mean, max) |"
    )
    print("|---|---|---|---|---|---|---|")
    for s, rs in by.items():
        hit = [r["errors"][r["chosen"]] <= r["errors"].min() + 0.05 for r in rs]
        ch = np.array([r["errors"][r["chosen"]] for r in rs])
        best = np.array([r["errors"].min() for r in rs])
        cost = ch - best
        miss = cost[~np.array(hit)]
        print(
            f"| {s} | {len(rs)} | {sum(len(r['errors']) for r in rs)} | {sum(hit)}/{len(rs)} | "
            f"{ch.mean():.2f} | {best.mean():.2f} | "
            f"{miss.mean() if len(miss) else 0:.2f}, {miss.max() if len(miss) else 0:.2f} |"
        )


def doubts(records, name=None, meta=None):
    """The doubt table: per set, the pairs whose chosen map is above 10 and at most 5, and
    how many of each ``unsure`` marked; with ``name``, written as results/NAME.json."""
    by = {}
    for r in records:
        by.setdefault(r["set"], []).append(r)
    table = harness.Table(
        ["set", "pairs", "mean", "> 10", "> 10 marked", "<= 5", "<= 5 marked", "5-10 marked"]
    )
    for s, rs in by.items():
        e = np.array([r["errors"][r["chosen"]] for r in rs])
        m = np.array([len(r["unsure"]) > 0 for r in rs])
        bad, good = e > 10, e <= 5
        mid = ~bad & ~good
        table.add(
            s,
            len(rs),
            round(float(e.mean()), 2),
            int(bad.sum()),
            int((m & bad).sum()),
            int(good.sum()),
            int((m & good).sum()),
            f"{int((m & mid).sum())}/{int(mid.sum())}",
        )
    if name:
        table.write(name, meta)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=harness.DATA)
    ap.add_argument("--sets", nargs="+", default=["faust", *POLICIES, *WITHIN, "tosca_noniso"])
    ap.add_argument("--every", type=int, default=6)
    ap.add_argument("--pairs", type=int, default=10)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--cache", default=None, help="spectrum cache folder (sfop prepare --cache)")
    ap.add_argument("--out", default=None, help="folder for one .pkl per pair")
    ap.add_argument(
        "--doubts",
        default=None,
        metavar="NAME",
        help="only print (and write as results/NAME.json) the doubt table of the pairs of "
        "--sets recorded in --out, matching nothing",
    )
    args = ap.parse_args()
    if args.doubts:
        jobs = jobs_for(args.data, args.sets, args.every, args.pairs)
        files = [os.path.join(args.out, f"{s}_{a}_{b}.pkl") for s, _, _, a, b in jobs]
        recs = []
        for f in files:
            if os.path.exists(f):
                with open(f, "rb") as fh:
                    recs.append(pickle.load(fh))
        meta = harness.stamp("python benchmarks/contest.py " + " ".join(sys.argv[1:]))
        print(f"# {len(recs)} of {len(files)} pairs recorded in {args.out}")
        doubts(recs, args.doubts, dict(meta, recorded=len(recs), pairs=len(files)))
        return
    if args.out:
        os.makedirs(args.out, exist_ok=True)
    # sorted by target: each process solves a target's geodesics once
    pairs = sorted(jobs_for(args.data, args.sets, args.every, args.pairs), key=lambda j: (j[0], j[2]))
    if args.out:  # resume: the pairs already recorded are not matched again
        done = [os.path.join(args.out, f"{s}_{a}_{b}.pkl") for s, _, _, a, b in pairs]
        pairs = [j for j, f in zip(pairs, done, strict=True) if not os.path.exists(f)]
    jobs = [(args.data, args.cache, j, args.out) for j in pairs]
    print(f"# {time.strftime('%Y-%m-%d')}, default preset, {len(jobs)} pairs")
    print("| set | pair | errors (chosen *) | Dirichlet ratio + coverage defect (f: flipped) | s |")
    print("|---|---|---|---|---|")
    import multiprocessing

    pool = multiprocessing.get_context("spawn").Pool(args.jobs) if args.jobs > 1 else None
    records = []
    for r in pool.imap(run_job, jobs) if pool else map(run_job, jobs):
        errs = " ".join(f"{e:.2f}{'*' if i == r['chosen'] else ''}" for i, e in enumerate(r["errors"]))
        st = " ".join(
            f"{d:.3f}+{c:.3f}{'f' if f else ''}"
            for d, c, f in zip(r["dirichlet"], r["coverage"], r["flipped"], strict=True)
        )
        print(
            f"| {r['set']} | {r['source']} -> {r['target']} | {errs} | {st} | {r['seconds']:.1f} |",
            flush=True,
        )
        records.append(r)
    summary(records)


if __name__ == "__main__":
    main()
