"""Accuracy on FAUST_r and TOSCA_r: mean geodesic error and seconds per pair.

    python benchmarks/accuracy.py --datasets faust tosca_iso tosca_noniso [--presets default fast]
                                  [--every N] [--limit N] [--cache DIR] [--name NAME] [--same-init]

FAUST_r: the 190 unordered pairs of tr_reg_080..099 (lower number -> higher).
TOSCA_r: the pairs of each set's ``bcicp_test_pairs.txt`` (``--every N``: every N-th).
Each pair is one ``sfop.match`` of two shapes prepared once (spectra and descriptors
outside the timing: seconds are the matching), pairs one after another as a user's
script runs them. Errors: :class:`harness.Errors` (the library's geodesic_error,
x100, sqrt-area); each sfop record also says whether the map was unsure and the seconds
of its flip correction (``unflip_seconds``). With ``--same-init`` every preset after the first refines the
first one's start (``p2p_init``): the refinements compared alone.

The baseline ``pyfm1`` / ``pyfm10`` (needs ``pip install -e ".[bench]"``) is pyFM's
pipeline: WKS (100 energies, every 5th), the fit with the orientation term at
K = (50, 50), ZoomOut 50 -> 200 with step 1 or 10; its seconds include its two
eigendecompositions (k = 200).

Writes ``benchmarks/results/NAME.json`` (default ``accuracy``) and prints the table.
"""

import argparse
import itertools
import os
import sys
import time

import numpy as np

import sfop

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import harness  # noqa: E402

SETS = {"faust": "FAUST_r", "tosca_iso": "TOSCA_r Isometric", "tosca_noniso": "TOSCA_r nonIsometric"}


def dataset(name):
    """(off dir, corres dir, list of (a, b) pairs) of one benchmark set."""
    if name == "faust":
        root = harness.require(os.path.join(harness.DATA, "FAUST_r"))
        names = [f"tr_reg_{i:03d}" for i in range(80, 100)]
        pairs = list(itertools.combinations(names, 2))
    else:
        root = os.path.join(harness.DATA, "TOSCA_r", "Isometric" if name == "tosca_iso" else "nonIsometric")
        with open(os.path.join(harness.require(root), "bcicp_test_pairs.txt")) as fh:
            pairs = [tuple(ln.split()[:2]) for ln in fh if ln.strip()]
    return os.path.join(root, "off"), os.path.join(root, "corres"), pairs


def pyfm_map(Va, Fa, Vb, Fb, step):
    """pyFM's map a -> b (its p2p_21 with mesh1 = b, mesh2 = a)."""
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    fm = FunctionalMapping(TriMesh(Vb, Fb, area_normalize=True), TriMesh(Va, Fa, area_normalize=True))
    fm.preprocess(n_descr=100, descr_type="WKS", subsample_step=5, k_process=200, k_descr=128)
    fm.fit(K=(50, 50), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=1e0)
    FM = fm.zoomout_refine(nit=150 // step, step=step)  # returned, not stored (pyfmaps 1.3)
    return np.asarray(fm.get_p2p(FM=FM), dtype=np.int64)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", nargs="+", default=list(SETS), choices=list(SETS))
    ap.add_argument("--presets", nargs="+", default=["default"])
    ap.add_argument("--every", type=int, default=1, help="every N-th pair only (a spread-out subset)")
    ap.add_argument("--limit", type=int, default=None, help="first N pairs only (quick look)")
    ap.add_argument("--same-init", action="store_true", help="later presets refine the first one's start")
    ap.add_argument("--cache", default=None, help="spectrum cache folder (sfop prepare --cache)")
    ap.add_argument("--name", default="accuracy", help="results file name")
    args = ap.parse_args()
    meta = harness.stamp("python benchmarks/accuracy.py " + " ".join(sys.argv[1:]))
    groups, records = {}, []
    for ds in args.datasets:
        off, corres, pairs = dataset(ds)
        pairs = pairs[:: args.every][: args.limit]
        shapes, meshes, errors = {}, {}, harness.Errors()
        per = {p: ([], []) for p in args.presets}
        for a, b in sorted(pairs, key=lambda p: p[1]):  # target by target: its geodesics once
            for n in (a, b):
                if n not in meshes:
                    meshes[n] = sfop.read_mesh(os.path.join(off, n + ".off"))
                    gt = sfop.read_ground_truth(os.path.join(corres, n + ".vts"))[:, 0]
                    meshes[n] = (*meshes[n], gt)
            start = None
            for preset in args.presets:
                extra = {}
                t = time.perf_counter()
                if preset.startswith("pyfm"):
                    p2p = pyfm_map(*meshes[a][:2], *meshes[b][:2], int(preset[4:]))
                else:
                    for n in (a, b):
                        if n not in shapes:
                            shapes[n] = sfop.prepare(os.path.join(off, n + ".off"), cache_dir=args.cache)
                    t = time.perf_counter()
                    res = sfop.match(shapes[a], shapes[b], preset, p2p_init=start)
                    p2p = res.p2p
                    extra = {"unsure": bool(res.unsure), "unflip_seconds": round(res.timings.unflip, 2)}
                    if args.same_init and start is None:
                        start = res.p2p_init
                sec = time.perf_counter() - t
                Vb, Fb, gtb = meshes[b]
                err = errors.error(p2p, b, Vb, Fb, meshes[a][2], gtb)
                per[preset][0].append(err)
                per[preset][1].append(sec)
                rec = {"set": ds, "preset": preset, "source": a, "target": b}
                records.append(dict(rec, error=round(err, 3), seconds=round(sec, 2), **extra))
                print(f"{ds} {preset} {a} -> {b}: {err:.2f} ({sec:.1f} s)", file=sys.stderr, flush=True)
        for preset, (e, s) in per.items():
            groups[f"{SETS[ds]}, {preset}" + (f", every {args.every}th pair" if args.every > 1 else "")] = (
                harness.summary(e, s)
            )
    harness.print_groups(groups)
    print("#", harness.write_results(args.name, meta, groups, records))


if __name__ == "__main__":
    main()
