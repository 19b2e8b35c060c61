"""Variants of the FAUST_remeshed ``iso`` meshes with parts decimated (writes data; not a test).

    pip install pyfqmr   # the decimation (quadric edge collapse); needed by this script only
    python benchmarks/variants.py --out /tmp/variants [--kinds ends front_ends] [--seed 0]

Each variant is an ``iso`` pose with some regions decimated to a quarter of their
vertices, the rest untouched (seeded, like ``FAUST_remeshed/mixed`` and ``mixedend``):

- ``ends``: both ends of the longest principal axis (the feet and the head, 15-25% of the
  area each): the parts that tell a body's front from its back are coarse on both;
- ``front_ends``: the same, and the front or the back half (a plane across the thinnest
  principal axis) as well.

Written to ``OUT/KIND/tr_reg_KIND_NNN.ply`` with ``.txt`` labels (the template vertex of the
nearest ``iso`` vertex, as in the data README), so that ``benchmarks/remeshed.py --kinds
within --policies KIND`` and ``benchmarks/contest.py --sets KIND`` read them with
``SFOP_DATA`` pointing at a folder holding ``FAUST_remeshed/KIND`` (a link to OUT/KIND).
The output is derived from MPI-FAUST: research use only, never into the project.
"""

import argparse
import os
import sys

import numpy as np
import trimesh
from scipy.spatial import cKDTree

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402

POSES = [f"{i:03d}" for i in range(80, 100)]
KINDS = ("ends", "front_ends")


def decimate_region(V, F, faces, keep=0.25):
    """(V', F'): the faces ``faces`` (a boolean mask) decimated to ``keep`` of their
    triangles, their border kept, the other faces untouched and stitched back."""
    import pyfqmr

    sub = F[faces]
    used = np.unique(sub)
    local = np.full(len(V), -1)
    local[used] = np.arange(len(used))
    simp = pyfqmr.Simplify()
    simp.setMesh(V[used], local[sub])
    simp.simplify_mesh(target_count=max(4, int(keep * len(sub))), aggressiveness=7, preserve_border=True)
    Vs, Fs, _ = simp.getMesh()
    rest = F[~faces]
    kept = np.unique(rest)
    # the border vertices keep their positions: stitch them to the untouched part's
    out_index = np.full(len(V), -1)
    out_index[kept] = np.arange(len(kept))
    d, j = cKDTree(V[kept]).query(Vs)
    on_border = d < 1e-9
    extra = np.flatnonzero(~on_border)
    index = np.where(on_border, out_index[kept[j]], -1)
    index[extra] = len(kept) + np.arange(len(extra))
    V2 = np.vstack([V[kept], Vs[extra]])
    F2 = np.vstack([out_index[rest], index[Fs]])
    # a face of the border that the decimation closed twice is kept once
    _, first = np.unique(np.sort(F2, axis=1), axis=0, return_index=True)
    F2 = F2[np.sort(first)]
    return V2, F2


def regions(V, F, kind, rng):
    """The face mask to decimate: principal axes of the surface, planes across them."""
    C = V[F].mean(axis=1)
    c0 = C.mean(axis=0)
    _, _, axes = np.linalg.svd(C - c0, full_matrices=False)
    t = (C - c0) @ axes[0]  # the longest axis: head to feet
    lo, hi = np.quantile(t, rng.uniform(0.15, 0.25)), np.quantile(t, 1 - rng.uniform(0.15, 0.25))
    mask = (t < lo) | (t > hi)
    if kind == "front_ends":
        s = (C - c0) @ axes[2]  # the thinnest axis: front to back
        mask |= s > 0 if rng.random() < 0.5 else s < 0
    return mask


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=harness.DATA)
    ap.add_argument("--out", required=True)
    ap.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    iso = harness.require(os.path.join(args.data, "FAUST_remeshed", "iso"))
    for kind in args.kinds:
        folder = os.path.join(args.out, kind)
        os.makedirs(folder, exist_ok=True)
        for n, pose in enumerate(POSES):
            rng = np.random.default_rng([args.seed, KINDS.index(kind), n])
            m = trimesh.load(os.path.join(iso, f"tr_reg_iso_{pose}.ply"), process=False)
            V, F = np.asarray(m.vertices, dtype=np.float64), np.asarray(m.faces, dtype=np.int64)
            labels = np.loadtxt(os.path.join(iso, f"tr_reg_iso_{pose}.txt"), dtype=np.int64)
            V2, F2 = decimate_region(V, F, regions(V, F, kind, rng))
            lab2 = labels[cKDTree(V).query(V2)[1]]
            stem = os.path.join(folder, f"tr_reg_{kind}_{pose}")
            trimesh.Trimesh(V2, F2, process=False).export(stem + ".ply")
            np.savetxt(stem + ".txt", lab2, fmt="%d")
            print(f"{kind} {pose}: {len(V)} -> {len(V2)} vertices", flush=True)


if __name__ == "__main__":
    main()
