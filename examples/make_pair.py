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

from sfop.geometry import icosphere

HERE = os.path.dirname(os.path.abspath(__file__))

# lobe directions (unit vectors), heights and widths: generic, so no symmetry
LOBES = [
    ((0.0, 0.0, 1.0), 0.9, 0.35),
    ((0.9, 0.1, -0.4), 0.6, 0.30),
    ((-0.5, 0.8, -0.3), 0.45, 0.28),
    ((-0.3, -0.9, -0.2), 0.7, 0.25),
    ((0.2, 0.5, 0.8), 0.25, 0.40),
]


def fibonacci_sphere(n):
    """Unit sphere triangulated as the convex hull of n Fibonacci points."""
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    phi = np.pi * (1 + 5**0.5) * i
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
