"""Accuracy benchmark on FAUST_r and TOSCA_r (prints figures; not a test).

Mean geodesic error (x100, / sqrt(area of the target), heat-method geodesics),
median, share of pairs above 10, and seconds per pair (matching only: spectra and
descriptors are computed once per shape, outside the timing), for each preset. Each
preset runs the whole `sfop.match`: the same initial-map search (the presets share
the default init block), whose hypotheses are then refined with the preset's own
schedule and chosen by the smoothness of that preset's final maps.

    python benchmarks/accuracy.py [--data ../shared/data] [--datasets faust tosca_iso tosca_noniso]
                                  [--presets default zoomout ...] [--jobs 2] [--limit N] [--every N]
                                  [--same-init] [--per-pair FILE]

With ``--same-init`` only the first preset runs the whole match; every other
preset refines the same start: the point map the first preset's winning
hypothesis was refined from (``MatchResult.p2p_init``), through
``sfop.match(..., p2p_init=...)`` (its refinement and flip check only). That
compares the refinements themselves, e.g. the default against plain ZoomOut from
the same initialisation; their s / pair is then the refinement's time alone.

FAUST_r: the 190 unordered pairs of tr_reg_080..099, matched in one direction
(lower number -> higher). TOSCA_r: the pairs of bcicp_test_pairs.txt.
Geodesic distances are computed once per target shape from its ground-truth
points and shared by all presets.

The baseline ``pyfm1`` / ``pyfm10`` (``--presets pyfm10``, needs ``pip install pyfmaps``)
is pyFM's pipeline as `benchmarks/speed_pyfm.py` runs it: WKS (100 energies, every
5th), the fit with the orientation term at K = (50, 50), ZoomOut 50 -> 200 with step 1
or 10; its seconds include its two eigendecompositions (k = 200), sfop's do not.
"""

import argparse
import itertools
import json
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

import sfop  # noqa: E402
from sfop.evaluate import Geodesics  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
_SHAPES = {}


def dataset(data, name):
    """(off dir, corres dir, list of (a, b) pairs)."""
    if name == "faust":
        root = os.path.join(data, "FAUST_r")
        names = [f"tr_reg_{i:03d}" for i in range(80, 100)]
        pairs = list(itertools.combinations(names, 2))
    else:
        root = os.path.join(data, "TOSCA_r", "Isometric" if name == "tosca_iso" else "nonIsometric")
        with open(os.path.join(root, "bcicp_test_pairs.txt")) as fh:
            pairs = [tuple(ln.split()[:2]) for ln in fh if ln.strip()]
    return os.path.join(root, "off"), os.path.join(root, "corres"), pairs


_OPTIONS = {"laplacian": "auto", "cache": None, "samples": "auto"}


def _set_options(laplacian, cache, samples):
    _OPTIONS.update(laplacian=laplacian, cache=cache, samples=samples)


def _shape(off, name):
    if name not in _SHAPES:
        _SHAPES[name] = sfop.prepare(os.path.join(off, name + ".off"), laplacian=_OPTIONS["laplacian"],
                                     cache_dir=_OPTIONS["cache"])  # fmt: skip
    return _SHAPES[name]


def _pyfm(off, a, b, step):
    """pyFM's map a -> b (its p2p_21 with mesh1 = b, mesh2 = a)."""
    from pyFM.functional import FunctionalMapping
    from pyFM.mesh import TriMesh

    Va, Fa = sfop.read_mesh(os.path.join(off, a + ".off"))
    Vb, Fb = sfop.read_mesh(os.path.join(off, b + ".off"))
    fm = FunctionalMapping(TriMesh(Vb, Fb, area_normalize=True), TriMesh(Va, Fa, area_normalize=True))
    fm.preprocess(n_descr=100, descr_type="WKS", subsample_step=5, k_process=200, k_descr=128)
    fm.fit(K=(50, 50), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=1e0)
    FM = fm.zoomout_refine(nit=150 // step, step=step)  # returned, not stored (pyfmaps 1.3)
    return np.asarray(fm.get_p2p(FM=FM), dtype=np.int64)


def _match(job):
    """Every preset on one pair: each a whole `sfop.match`, or with same_init the presets
    after the first refine the first one's start map (`p2p_init`)."""
    off, a, b, presets, same_init = job
    sfop_presets = [p for p in presets if not p.startswith("pyfm")]
    A, B = (_shape(off, a), _shape(off, b)) if sfop_presets else (None, None)
    out, start = [], None
    for preset in presets:
        t = time.perf_counter()
        if preset.startswith("pyfm"):
            out.append((a, b, preset, _pyfm(off, a, b, int(preset[4:])), time.perf_counter() - t))
            continue
        res = sfop.match(A, B, preset, p2p_init=start, samples=_OPTIONS["samples"])
        out.append((a, b, preset, res.p2p, time.perf_counter() - t))
        if same_init and start is None:
            start = res.p2p_init
    return out


def _distances(job):
    off, corres, b = job
    V, F = sfop.read_mesh(os.path.join(off, b + ".off"))
    gt = sfop.read_ground_truth(os.path.join(corres, b + ".vts"))[:, 0]
    geo = Geodesics(V, F)
    uniq = np.unique(gt)
    D = np.vstack([geo.distances(uniq[i : i + 128]) for i in range(0, len(uniq), 128)]).astype(np.float32)
    return b, uniq, D / np.sqrt(geo.area)


def main():
    ap = argparse.ArgumentParser(description="sfop accuracy benchmark")
    ap.add_argument("--data", default=os.path.join(HERE, "..", "..", "shared", "data"))
    ap.add_argument("--datasets", nargs="+", default=["faust", "tosca_iso", "tosca_noniso"])
    ap.add_argument("--presets", nargs="+", default=sfop.preset_names())
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--limit", type=int, default=None, help="first N pairs only (quick look)")
    ap.add_argument("--every", type=int, default=1, help="every N-th pair only (a spread-out subset)")
    ap.add_argument(
        "--same-init", action="store_true", help="presets after the first refine the first one's start map"
    )
    ap.add_argument("--per-pair", default=None, help="also write one JSON line per pair to this file")
    ap.add_argument("--laplacian", default="auto", help="every shape's operator (sfop match --laplacian)")
    ap.add_argument("--cache", default=None, help="spectrum cache folder (sfop prepare --cache)")
    ap.add_argument("--samples", default="auto", help="refinement samples (sfop match --samples)")
    args = ap.parse_args()
    samples = args.samples if args.samples == "auto" else int(args.samples)
    from multiprocessing import Pool

    print(
        f"# sfop {sfop.__version__}, {time.strftime('%Y-%m-%d')}, jobs={args.jobs}, "
        f"laplacian {args.laplacian}, samples {args.samples}"
        + (f", same init: presets after {args.presets[0]} refine its start map" if args.same_init else "")
    )
    print("| dataset | preset | pairs | mean | median | pairs > 10 | s / pair |")
    print("|---|---|---|---|---|---|---|")
    for ds in args.datasets:
        off, corres, pairs = dataset(args.data, ds)
        if not os.path.isdir(off):
            print(f"# {ds}: no data at {off}, skipped", file=sys.stderr)
            continue
        pairs = pairs[:: args.every]
        pairs = pairs[: args.limit] if args.limit else pairs
        gt = {
            n: sfop.read_ground_truth(os.path.join(corres, n + ".vts"))[:, 0]
            for n in {x for p in pairs for x in p}
        }
        with Pool(
            args.jobs, initializer=_set_options, initargs=(args.laplacian, args.cache, samples)
        ) as pool:
            dist = {
                b: (u, D)
                for b, u, D in pool.imap_unordered(
                    _distances, [(off, corres, b) for b in sorted({p[1] for p in pairs})]
                )
            }
            jobs = [(off, a, b, args.presets, args.same_init) for a, b in pairs]
            results = [r for rs in pool.map(_match, jobs, chunksize=2) for r in rs]
        for pr in args.presets:
            errs, secs = [], []
            for a, b, p, p2p, sec in results:
                if p != pr:
                    continue
                u, D = dist[b]
                row = np.searchsorted(u, gt[b])
                errs.append(100 * D[row, p2p[gt[a]]].mean())
                secs.append(sec)
                if args.per_pair:
                    with open(args.per_pair, "a") as fh:
                        fh.write(
                            json.dumps(
                                {
                                    "dataset": ds,
                                    "preset": pr,
                                    "source": a,
                                    "target": b,
                                    "error": round(float(errs[-1]), 3),
                                    "seconds": round(sec, 2),
                                }
                            )
                            + "\n"
                        )
            e = np.array(errs)
            print(
                f"| {ds} | {pr} | {len(e)} | {e.mean():.2f} | {np.median(e):.2f} | "
                f"{100 * (e > 10).mean():.1f}% | {np.mean(secs):.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
