"""Make the example pair: two procedural 'creatures' with different triangulations.

Both meshes are the same blobby, asymmetric surface (a sphere pushed out into
five lobes of different sizes), triangulated differently:
  a.off  an icosphere (subdivided icosahedron), 2,562 vertices;
  b.off  the convex hull of a Fibonacci point set, 3,000 vertices, then bent
         by a smooth twist (a mild non-isometric deformation).
gt.txt holds the ground truth: line i is the vertex of b at the same point of the
underlying sphere as vertex i of a (nearest direction), 0-based.

Everything here is generated; the files are free to use (CC0).
Run: python examples/make_pair.py  (rewrites a.off, b.off, gt.txt beside it)
"""
import os

import numpy as np
from scipy.spatial import ConvexHull, cKDTree

HERE = os.path.dirname(os.path.abspath(__file__))

# lobe directions (unit vectors), heights and widths: generic, so no symmetry
LOBES = [((0.0, 0.0, 1.0), 0.9, 0.35), ((0.9, 0.1, -0.4), 0.6, 0.30),
         ((-0.5, 0.8, -0.3), 0.45, 0.28), ((-0.3, -0.9, -0.2), 0.7, 0.25),
         ((0.2, 0.5, 0.8), 0.25, 0.40)]


def icosphere(level):
    """Unit icosphere: (V, F) with outward-oriented faces."""
    t = (1 + 5 ** 0.5) / 2
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t],
                  [0, -1, -t], [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9],
                  [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2],
                  [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10],
                  [8, 6, 7], [9, 8, 1]])
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    for _ in range(level):
        edges = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = V[uniq].mean(axis=1)
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = len(F)
        e01, e12, e20 = (len(V) + inv.reshape(-1)[i * m:(i + 1) * m] for i in range(3))
        V = np.vstack([V, mid])
        F = np.vstack([np.c_[F[:, 0], e01, e20], np.c_[F[:, 1], e12, e01],
                       np.c_[F[:, 2], e20, e12], np.c_[e01, e12, e20]])
    return V, F


def fibonacci_sphere(n):
    """Unit sphere triangulated as the convex hull of n Fibonacci points."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5 ** 0.5) * i
    r = np.sqrt(1 - z * z)
    V = np.c_[r * np.cos(phi), r * np.sin(phi), z]
    F = ConvexHull(V).simplices
    # orient outward
    nrm = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    flip = (nrm * V[F].mean(axis=1)).sum(axis=1) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    return V, F


def blob(D):
    """Push unit directions D (n, 3) out into the lobed surface."""
    r = np.ones(len(D))
    for d, h, w in LOBES:
        d = np.asarray(d) / np.linalg.norm(d)
        r += h * np.exp(-(1 - D @ d) / (w * w))
    return D * r[:, None]


def twist(V, angle=0.5):
    """Rotate about the z axis by an angle growing with height (a smooth bend)."""
    a = angle * V[:, 2] / np.abs(V[:, 2]).max()
    c, s = np.cos(a), np.sin(a)
    return np.c_[c * V[:, 0] - s * V[:, 1], s * V[:, 0] + c * V[:, 1], V[:, 2]]


def write_off(path, V, F):
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(V)} {len(F)} 0\n")
        np.savetxt(fh, V, fmt="%.6f")
        np.savetxt(fh, np.c_[np.full(len(F), 3), F], fmt="%d")


def main(out=HERE):
    Da, Fa = icosphere(4)
    Db, Fb = fibonacci_sphere(3000)
    gt = cKDTree(Db).query(Da)[1]
    write_off(os.path.join(out, "a.off"), blob(Da), Fa)
    write_off(os.path.join(out, "b.off"), twist(blob(Db)) * 1.3 + [0.5, 0.0, 0.2], Fb)
    np.savetxt(os.path.join(out, "gt.txt"), gt, fmt="%d")


if __name__ == "__main__":
    main()
