"""The evaluator checked against independent geodesics, on the pairs where it matters.

    python benchmarks/evaluator.py [--pairs nonIsometric:8_gorilla_01:8_man_01 Isometric:victoria2:victoria4]
                                   [--points 200]

For each TOSCA_r pair (``SET:SOURCE:TARGET``) the default map is scored four ways on
the same ground-truth points: ``sfop.geodesic_error`` (what ``sfop eval`` prints:
potpourri3d's heat method on the intrinsic Delaunay triangulation), libigl's exact
polyhedral geodesics and Dijkstra on the mesh edges (an upper bound), both on
``--points`` evenly spread ground-truth rows (exact geodesics are slow), with
``sfop.geodesic_error`` on those rows too. Writes
``benchmarks/results/evaluator.json``.
"""

import argparse
import os
import sys

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

import sfop
from sfop.evaluate import Geodesics

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402


def exact(V, F, src, dst):
    """libigl's exact geodesic d(src[i], dst[i])."""
    import igl

    none = np.array([], dtype=np.int64)
    out = np.empty(len(src))
    for i, (s, t) in enumerate(zip(src, dst, strict=True)):
        out[i] = igl.exact_geodesic(V, F, np.array([s]), none, np.array([t]), none)[0]
    return out


def edge_paths(V, F, src, dst):
    """Dijkstra on the edge graph: d(src[i], dst[i]) along edges (at least the geodesic)."""
    E = np.vstack([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    w = np.linalg.norm(V[E[:, 0]] - V[E[:, 1]], axis=1)
    G = sp.coo_matrix((w, (E[:, 0], E[:, 1])), shape=(len(V),) * 2).tocsr()
    uniq, inv = np.unique(src, return_inverse=True)
    D = dijkstra(G.maximum(G.T), indices=uniq)
    return D[inv, dst]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--pairs", nargs="+", default=["nonIsometric:8_gorilla_01:8_man_01", "Isometric:victoria2:victoria4"]
    )
    ap.add_argument("--points", type=int, default=200, help="ground-truth rows for the exact geodesics")
    args = ap.parse_args()
    meta = harness.stamp("python benchmarks/evaluator.py " + " ".join(sys.argv[1:]))
    table = None
    for spec in args.pairs:
        kind, a, b = spec.split(":")
        root = harness.require(os.path.join(harness.DATA, "TOSCA_r", kind))
        (Va, Fa), (Vb, Fb) = (sfop.read_mesh(os.path.join(root, "off", n + ".off")) for n in (a, b))
        ga, gb = (sfop.read_ground_truth(os.path.join(root, "corres", n + ".vts"))[:, 0] for n in (a, b))
        p2p = sfop.match((Va, Fa), (Vb, Fb)).p2p
        geo = Geodesics(Vb, Fb, memo=True)  # the rows' distances solved once for both scores
        scale = np.sqrt(geo.area)
        full = 100 * sfop.geodesic_error(p2p, Vb, Fb, ga, gb, geo=geo).mean
        rows_k = np.linspace(0, len(ga) - 1, min(args.points, len(ga))).astype(int)
        ia, ib = ga[rows_k], gb[rows_k]
        ours = 100 * sfop.geodesic_error(p2p, Vb, Fb, ia, ib, geo=geo).mean
        ex = 100 * exact(Vb, Fb, ib, p2p[ia]).mean() / scale
        dj = 100 * edge_paths(Vb, Fb, ib, p2p[ia]).mean() / scale
        if table is None:
            n = len(rows_k)
            columns = ["pair", "sfop eval, all rows", f"sfop eval, {n} rows", f"exact (libigl), {n} rows"]
            table = harness.Table(columns + [f"Dijkstra on edges, {n} rows"])
        table.add(f"{kind} {a} -> {b}", f"{full:.2f}", f"{ours:.2f}", f"{ex:.2f}", f"{dj:.2f}")
    table.write("evaluator", meta)


if __name__ == "__main__":
    main()
