"""Error against the number of landmarks, on FAUST_r and TOSCA_r (prints figures; not a test).

    python benchmarks/landmarks.py --datasets tosca_noniso tosca_iso faust --counts 0 1 3 5 10 \
        [--every N] [--limit N] [--presets default] [--cache DIR] [--name NAME]

For each pair of ``benchmarks/accuracy.py``'s sets and each landmark count L, one
``sfop.match(a, b, preset, landmarks=(ia, ib))`` on shapes prepared once, as a user's
script runs it. The landmarks are picked from the ground truth, deterministically: the
first L farthest-point samples (:func:`sfop.sampling.farthest_point_sampling`, from the
point farthest from the centroid) of the source's ground-truth points, each with its
ground-truth partner on the target. Errors: :class:`harness.Errors` (the library's
geodesic_error, x100, sqrt-area), over every ground-truth point (the landmarks included).

Writes ``benchmarks/results/NAME.json`` (default ``landmarks``) and prints the table.
"""

import argparse
import os
import sys
import time

import sfop
from sfop.sampling import farthest_point_sampling

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import accuracy  # noqa: E402
import harness  # noqa: E402


def landmarks_of(Va, gt_a, gt_b, count):
    """``(ia, ib)``: ``count`` ground-truth pairs spread over the source (farthest-point
    samples of its ground-truth points), or None for 0."""
    if not count:
        return None
    rows = farthest_point_sampling(Va[gt_a], count)
    return gt_a[rows], gt_b[rows]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", nargs="+", default=["tosca_noniso"], choices=list(accuracy.SETS))
    ap.add_argument("--counts", nargs="+", type=int, default=[0, 1, 3, 5, 10])
    ap.add_argument("--presets", nargs="+", default=["default"])
    ap.add_argument("--every", type=int, default=1, help="every N-th pair only (a spread-out subset)")
    ap.add_argument("--limit", type=int, default=None, help="first N pairs only (quick look)")
    ap.add_argument("--cache", default=None, help="spectrum cache folder (sfop prepare --cache)")
    ap.add_argument("--name", default="landmarks", help="results file name")
    args = ap.parse_args()
    meta = harness.stamp("python benchmarks/landmarks.py " + " ".join(sys.argv[1:]))
    groups, records = {}, []
    for ds in args.datasets:
        off, corres, pairs = accuracy.dataset(ds)
        pairs = pairs[:: args.every][: args.limit]
        shapes, meshes, errors = {}, {}, harness.Errors()
        per = {(p, c): ([], []) for p in args.presets for c in args.counts}
        for a, b in sorted(pairs, key=lambda p: p[1]):  # target by target: its geodesics once
            for n in (a, b):
                if n not in meshes:
                    V, F = sfop.read_mesh(os.path.join(off, n + ".off"))
                    meshes[n] = (V, F, sfop.read_ground_truth(os.path.join(corres, n + ".vts"))[:, 0])
                    shapes[n] = sfop.prepare(os.path.join(off, n + ".off"), cache_dir=args.cache)
            (Va, _, gta), (Vb, Fb, gtb) = meshes[a], meshes[b]
            for preset in args.presets:
                for count in args.counts:
                    lm = landmarks_of(Va, gta, gtb, count)
                    t = time.perf_counter()
                    res = sfop.match(shapes[a], shapes[b], preset, landmarks=lm)
                    sec = time.perf_counter() - t
                    err = errors.error(res.p2p, b, Vb, Fb, gta, gtb)
                    per[preset, count][0].append(err)
                    per[preset, count][1].append(sec)
                    records.append(
                        {
                            "set": ds,
                            "preset": preset,
                            "landmarks": count,
                            "source": a,
                            "target": b,
                            "error": round(err, 3),
                            "seconds": round(sec, 2),
                            "unsure": bool(res.unsure),
                        }
                    )
                    print(
                        f"{ds} {preset} L={count} {a} -> {b}: {err:.2f} ({sec:.1f} s)"
                        + (" unsure" if res.unsure else ""),
                        file=sys.stderr,
                        flush=True,
                    )
        sub = f", every {args.every}th pair" if args.every > 1 else ""
        for (preset, count), (e, s) in per.items():
            groups[f"{accuracy.SETS[ds]}, {preset}, {count} landmarks{sub}"] = harness.summary(e, s)
    harness.print_groups(groups)
    print("#", harness.write_results(args.name, meta, groups, records))


if __name__ == "__main__":
    main()
