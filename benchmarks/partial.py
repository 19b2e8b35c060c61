"""Partial shapes: parts of TOSCA_r and FAUST_r shapes, matched onto a whole in another pose
(writes data, prints figures; not a test).

    python benchmarks/partial.py make --out P [--seed 0] [--per-kind 10]
    python benchmarks/partial.py run --parts P [--kinds cuts holes views] [--jobs 2] [--cache C]

``make`` writes, for each kind, ``--per-kind`` parts from seeded sources (half from FAUST_r's
test shapes ``tr_reg_080`` ... ``tr_reg_099``, half from TOSCA_r Isometric), each paired
with a whole of the same body in another pose (FAUST_r: the same person; TOSCA_r: the same
class):

- ``cuts``: the faces on the kept side of one to three planes of random direction through
  random points of the shape, keeping 40-90% of the area;
- ``holes``: 3-10 geodesic disks (shortest paths over the edges) removed, 10-40% of the area
  in all;
- ``views``: the faces a depth camera sees from one random direction (front-facing and
  nearest to the camera in a 512 x 512 depth buffer), 30-60% of the area.

Each part is the largest connected piece of what is kept (a redraw when its area is outside
the kind's range), written as ``P/KIND/NAME.off`` with ``P/KIND/NAME.idx`` (the source
vertex of each part vertex, 0-based: the ground truth) and a line ``part whole name
source`` in ``P/KIND/pairs.txt``. The output is derived from the research data sets: it
stays out of the project.

``run`` matches each part onto its whole with ``sfop.match`` (default preset) and prints per
kind the mean geodesic error (x100, sqrt-area of the whole) over the part's ground-truth
points (the source's ``.vts`` rows whose vertex the part kept), median, worst, share above
10, seconds per pair, the share of pairs sfop reported unsure and the part's boundary length
over the square root of its area; written to ``benchmarks/results/NAME.json``.
"""

import argparse
import os
import sys
import time

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components, dijkstra

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402

import sfop  # noqa: E402
from sfop.geometry import face_areas, face_normals_areas  # noqa: E402
from sfop.io import read_ground_truth, write_off  # noqa: E402
from sfop.parallel import parallel_map  # noqa: E402
from sfop.partial import boundary_ratio  # noqa: E402

KINDS = {"cuts": (0.4, 0.9), "holes": (0.6, 0.9), "views": (0.3, 0.6)}  # kept share of the area
TOSCA_CLASSES = ("cat", "centaur", "david", "dog", "horse", "michael", "victoria", "wolf")


def sources(data, rng, n):
    """``n`` (source, whole, corres folder) triples: half FAUST_r test poses (the same
    person), half TOSCA_r Isometric (the same class), seeded."""
    out = []
    for i in range(n):
        if i % 2 == 0:
            person = rng.integers(8, 10) * 10
            a, b = rng.choice(10, 2, replace=False) + person
            folder = os.path.join(data, "FAUST_r")
            out.append(
                (f"{folder}/off/tr_reg_{a:03d}.off", f"{folder}/off/tr_reg_{b:03d}.off", f"{folder}/corres")
            )
        else:
            folder = os.path.join(data, "TOSCA_r", "Isometric")
            cls = TOSCA_CLASSES[rng.integers(len(TOSCA_CLASSES))]
            poses = sorted(
                f
                for f in os.listdir(os.path.join(folder, "off"))
                if os.path.splitext(f)[0].rstrip("0123456789") == cls
            )
            a, b = rng.choice(len(poses), 2, replace=False)
            out.append((f"{folder}/off/{poses[a]}", f"{folder}/off/{poses[b]}", f"{folder}/corres"))
    return out


def largest_piece(V, F, keep):
    """The faces ``keep`` (bool per face) reduced to their largest connected piece (by
    area, through shared vertices): (part vertices as source indices, part faces)."""
    idx = np.flatnonzero(keep)
    f = F[idx]
    n = len(V)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]]])
    g = coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(n, n))
    _, label = connected_components(g, directed=False)
    area = face_areas(V, f)
    share = np.bincount(label[f[:, 0]], weights=area, minlength=n)
    f = f[label[f[:, 0]] == np.argmax(share)]
    used = np.unique(f)
    remap = np.full(n, -1)
    remap[used] = np.arange(len(used))
    return used, remap[f]


def cut_faces(V, F, rng):
    c = V[F].mean(axis=1)
    keep = np.ones(len(F), dtype=bool)
    for _ in range(rng.integers(1, 4)):
        d = rng.normal(size=3)
        d /= np.linalg.norm(d)
        p = V[rng.integers(len(V))]
        keep &= (c - p) @ d < 0
    return keep


def hole_faces(V, F, rng):
    n_holes = int(rng.integers(3, 11))
    target = rng.uniform(0.1, 0.4) * face_areas(V, F).sum()
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    w = np.linalg.norm(V[e[:, 0]] - V[e[:, 1]], axis=1)
    g = coo_matrix((w, (e[:, 0], e[:, 1])), shape=(len(V), len(V))).tocsr()
    centres = rng.choice(len(V), n_holes, replace=False)
    dist = dijkstra(g, directed=False, indices=centres).min(axis=0)
    # the radius that removes the target area (each face by its farthest vertex)
    far = dist[F].max(axis=1)
    order = np.argsort(far)
    cum = np.cumsum(face_areas(V, F)[order])
    r = far[order][min(np.searchsorted(cum, target), len(order) - 1)]
    return far > r


def view_faces(V, F, rng, size=512):
    d = rng.normal(size=3)
    d /= np.linalg.norm(d)
    u = np.cross(d, [1.0, 0, 0] if abs(d[0]) < 0.9 else [0, 1.0, 0])
    u /= np.linalg.norm(u)
    v = np.cross(d, u)
    N, _ = face_normals_areas(V, F)
    front = N @ d < 0  # the camera looks along d
    P = np.stack([V @ u, V @ v], axis=1)
    z = V @ d
    lo, hi = P.min(axis=0), P.max(axis=0)
    scale = (size - 1) / (hi - lo).max()
    # every face sampled at barycentric points: the nearest depth per pixel
    bary = np.array(
        [(a, b, 1 - a - b) for a in np.linspace(0, 1, 7) for b in np.linspace(0, 1, 7) if a + b <= 1]
    )
    pix = ((bary @ P[F].transpose(1, 0, 2).reshape(3, -1)).reshape(len(bary), len(F), 2) - lo) * scale
    depth = (bary @ z[F].T).reshape(len(bary), len(F))
    cell = np.round(pix).astype(int)
    flat = cell[..., 0] * size + cell[..., 1]
    buf = np.full(size * size, np.inf)
    np.minimum.at(buf, flat.ravel(), depth.ravel())
    tol = 2.0 / scale
    seen = (depth <= buf[flat] + tol).mean(axis=0) >= 0.5
    return front & seen


MAKERS = {"cuts": cut_faces, "holes": hole_faces, "views": view_faces}


def make(args):
    rng = np.random.default_rng(args.seed)
    for kind, (lo, hi) in KINDS.items():
        folder = os.path.join(args.out, kind)
        os.makedirs(folder, exist_ok=True)
        lines = []
        for i, (src, whole, corres) in enumerate(sources(args.data, rng, args.per_kind)):
            V, F = sfop.read_mesh(src)
            V, F = np.asarray(V, dtype=float), np.asarray(F)
            total = face_areas(V, F).sum()
            for _ in range(200):
                used, f = largest_piece(V, F, MAKERS[kind](V, F, rng))
                share = face_areas(V[used], f).sum() / total
                if lo <= share <= hi:
                    break
            else:
                raise RuntimeError(f"{kind}: no part of {src} within {lo}-{hi} of the area")
            stem = os.path.splitext(os.path.basename(src))[0]
            name = f"{kind}_{i:02d}_{stem}"
            write_off(os.path.join(folder, name + ".off"), V[used], f)
            np.savetxt(os.path.join(folder, name + ".idx"), used, fmt="%d")
            lines.append(f"{name}.off {whole} {name} {src} {corres}")
            print(
                f"{kind} {name}: {share:.2f} of the area, {len(used)} vertices -> {os.path.basename(whole)}"
            )
        with open(os.path.join(folder, "pairs.txt"), "w") as fh:
            fh.write("\n".join(lines) + "\n")


def run_pair(job):
    folder, line, cache = job
    part, whole, name, src, corres = line.split()
    path = os.path.join(folder, part)
    used = np.loadtxt(os.path.join(folder, name + ".idx"), dtype=np.int64)
    stem = lambda p: os.path.splitext(os.path.basename(p))[0]  # noqa: E731
    gs = read_ground_truth(os.path.join(corres, stem(src) + ".vts"))[:, 0]
    gw = read_ground_truth(os.path.join(corres, stem(whole) + ".vts"))[:, 0]
    inv = np.full(int(max(used.max(), gs.max())) + 1, -1)
    inv[used] = np.arange(len(used))
    rows = inv[gs] >= 0
    t = time.perf_counter()
    res = sfop.match(path, whole, cache_dir=cache)
    seconds = time.perf_counter() - t
    V, F = sfop.read_mesh(whole)
    err = 100 * sfop.geodesic_error(res.p2p, V, F, inv[gs[rows]], gw[rows]).mean
    Vp, Fp = sfop.read_mesh(path)
    return name, float(err), seconds, bool(res.unsure), boundary_ratio(np.asarray(Vp), np.asarray(Fp))


def run(args):
    meta = harness.stamp("python benchmarks/partial.py " + " ".join(sys.argv[1:]))
    table = harness.Table(
        ["kind", "pairs", "mean", "median", "worst", "> 10", "s / pair", "unsure", "boundary / sqrt(area)"]
    )
    for kind in args.kinds:
        folder = os.path.join(args.parts, kind)
        with open(os.path.join(folder, "pairs.txt")) as fh:
            lines = [x for x in fh.read().splitlines() if x.strip()]
        out = parallel_map(run_pair, [(folder, x, args.cache) for x in lines], args.jobs)
        for name, err, s, unsure, b in out:
            print(f"{name}: {err:.2f} ({s:.1f} s){' unsure' if unsure else ''}, boundary {b:.2f}")
        e = np.array([o[1] for o in out])
        table.add(
            kind,
            len(e),
            round(e.mean(), 2),
            round(float(np.median(e)), 2),
            round(e.max(), 1),
            f"{100 * (e > 10).mean():.0f}%",
            round(np.mean([o[2] for o in out]), 1),
            f"{sum(o[3] for o in out)}/{len(out)}",
            f"{min(o[4] for o in out):.2f}-{max(o[4] for o in out):.2f}",
        )
    table.write(args.name, meta)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    m = sub.add_parser("make")
    m.add_argument("--data", default=harness.DATA)
    m.add_argument("--out", required=True)
    m.add_argument("--seed", type=int, default=0)
    m.add_argument("--per-kind", type=int, default=10)
    r = sub.add_parser("run")
    r.add_argument("--parts", required=True)
    r.add_argument("--kinds", nargs="+", default=list(KINDS))
    r.add_argument("--jobs", type=int, default=1)
    r.add_argument("--cache", default=None)
    r.add_argument("--name", default="partial")
    args = ap.parse_args()
    harness.require(getattr(args, "data", harness.DATA))
    make(args) if args.cmd == "make" else run(args)


if __name__ == "__main__":
    main()
