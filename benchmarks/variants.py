"""Variants of FAUST_remeshed shapes: parts decimated, clouds made uneven (writes data; not a test).

    pip install pyfqmr   # the decimation (quadric edge collapse); needed by the mesh kinds only
    python benchmarks/variants.py --out /tmp/variants [--kinds ends front_ends] [--seed 0]
    python benchmarks/variants.py --out /tmp/variants --kinds cloud_uneven cloud_outliers cloud_bare
    python benchmarks/variants.py --out /tmp/variants --kinds aniso_r

Each variant is an ``iso`` pose with some regions decimated to a quarter of their
vertices, the rest untouched (seeded, like ``FAUST_remeshed/mixed`` and ``mixedend``):

- ``ends``: both ends of the longest principal axis (the feet and the head, 15-25% of the
  area each): the parts that tell a body's front from its back are coarse on both;
- ``front_ends``: the same, and the front or the back half (a plane across the thinnest
  principal axis) as well.

An anisotropic kind of other bodies, from FAUST_r's training shapes (``tr_reg_000`` ...
``tr_reg_079``, every 8th: 8 people in 10 poses), for checking what is developed on
FAUST_a on shapes it was not developed on:

- ``aniso_r``: a half of the body on one side of a plane of random direction through a
  random point (30-60% of the area) decimated to a quarter of its vertices, so that the
  edges there are about twice as long (as FAUST_a's: resolution varying across a body),
  written in FAUST_r's layout: ``OUT/aniso_r/off/tr_reg_NNN.off`` and
  ``OUT/aniso_r/corres/tr_reg_NNN.vts`` (FAUST_r's rows, each the vertex nearest to the
  original one), so that ``sfop batch --gt-dir`` reads it.

Point-cloud kinds, from the ``cloud`` poses (seeded the same way):

- ``cloud_uneven``: the front or the back half keeps a quarter of its points;
- ``cloud_outliers``: 2% more points, each a copy of a random point moved off the surface
  by up to 5% of the body's length in a random direction, with a random normal
  (label -1: no ground truth);
- ``cloud_bare``: the points without their normals (sfop estimates them).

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
CLOUD_KINDS = ("cloud_uneven", "cloud_outliers", "cloud_bare")
ANISO_KINDS = ("aniso_r",)
ANISO_POSES = [f"{i:03d}" for i in range(0, 80, 8)]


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


def half_space(V, F, rng):
    """The faces on one side of a plane of random direction through the surface, holding
    30-60% of its area (a smooth sizing field: one coarse region, one fine)."""
    C = V[F].mean(axis=1)
    area = np.linalg.norm(np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]]), axis=1)
    d = rng.standard_normal(3)
    t = C @ (d / np.linalg.norm(d))
    order = np.argsort(t)
    share = np.cumsum(area[order]) / area.sum()
    mask = np.zeros(len(F), dtype=bool)
    mask[order[share <= rng.uniform(0.3, 0.6)]] = True
    return mask


def aniso_variant(data, out, seed):
    """``aniso_r``: FAUST_r training shapes with a half decimated (see the module docstring)."""
    import sfop

    root = os.path.join(data, "FAUST_r")
    harness.require(root)
    for sub in ("off", "corres"):
        os.makedirs(os.path.join(out, "aniso_r", sub), exist_ok=True)
    for n, pose in enumerate(ANISO_POSES):
        rng = np.random.default_rng([seed, 20, n])
        V, F = sfop.read_mesh(os.path.join(root, "off", f"tr_reg_{pose}.off"))
        vts = np.loadtxt(os.path.join(root, "corres", f"tr_reg_{pose}.vts"), dtype=np.int64) - 1
        V2, F2 = decimate_region(V, F, half_space(V, F, rng))
        near = cKDTree(V2).query(V[vts])[1]
        stem = os.path.join(out, "aniso_r", "{}", f"tr_reg_{pose}")
        trimesh.Trimesh(V2, F2, process=False).export(stem.format("off") + ".off")
        np.savetxt(stem.format("corres") + ".vts", near + 1, fmt="%d")
        print(f"aniso_r {pose}: {len(V)} -> {len(V2)} vertices", flush=True)


def cloud_variant(P, N, labels, kind, rng):
    """(P', N' or None, labels') of one cloud for a point-cloud kind."""
    c0 = P.mean(axis=0)
    _, _, axes = np.linalg.svd(P - c0, full_matrices=False)
    if kind == "cloud_uneven":
        s = (P - c0) @ axes[2]  # the thinnest axis: front to back
        half = s > 0 if rng.random() < 0.5 else s < 0
        keep = ~half | (rng.random(len(P)) < 0.25)
        return P[keep], N[keep], labels[keep]
    if kind == "cloud_outliers":
        m = int(round(0.02 * len(P)))
        length = np.ptp((P - c0) @ axes[0])
        d = rng.standard_normal((m, 3))
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        Q = P[rng.integers(0, len(P), m)] + d * rng.uniform(0, 0.05 * length, (m, 1))
        R = rng.standard_normal((m, 3))
        R /= np.linalg.norm(R, axis=1, keepdims=True)
        return np.vstack([P, Q]), np.vstack([N, R]), np.concatenate([labels, np.full(m, -1)])
    return P, None, labels  # cloud_bare


def write_cloud(path, P, N=None):
    """An ASCII PLY of points (and normals), no faces."""
    cols = ["x", "y", "z"] + (["nx", "ny", "nz"] if N is not None else [])
    with open(path, "w") as fh:
        fh.write(f"ply\nformat ascii 1.0\nelement vertex {len(P)}\n")
        fh.writelines(f"property float {c}\n" for c in cols)
        fh.write("end_header\n")
        np.savetxt(fh, P if N is None else np.hstack([P, N]), fmt="%.6f")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=harness.DATA)
    ap.add_argument("--out", required=True)
    ap.add_argument("--kinds", nargs="+", default=list(KINDS), choices=KINDS + CLOUD_KINDS + ANISO_KINDS)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if "aniso_r" in args.kinds:
        aniso_variant(args.data, args.out, args.seed)
    kinds = [k for k in args.kinds if k not in ANISO_KINDS]
    if not kinds:
        return
    iso = harness.require(os.path.join(args.data, "FAUST_remeshed", "iso"))
    clouds = os.path.join(args.data, "FAUST_remeshed", "cloud")
    for kind in kinds:
        folder = os.path.join(args.out, kind)
        os.makedirs(folder, exist_ok=True)
        for n, pose in enumerate(POSES):
            if kind in CLOUD_KINDS:
                import sfop

                rng = np.random.default_rng([args.seed, 10 + CLOUD_KINDS.index(kind), n])
                P, N = sfop.read_point_cloud(os.path.join(clouds, f"tr_reg_cloud_{pose}.ply"))
                labels = np.loadtxt(os.path.join(clouds, f"tr_reg_cloud_{pose}.txt"), dtype=np.int64)
                P2, N2, lab2 = cloud_variant(P, N, labels, kind, rng)
                stem = os.path.join(folder, f"tr_reg_{kind}_{pose}")
                write_cloud(stem + ".ply", P2, N2)
                np.savetxt(stem + ".txt", lab2, fmt="%d")
                print(f"{kind} {pose}: {len(P)} -> {len(P2)} points", flush=True)
                continue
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
