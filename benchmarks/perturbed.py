"""Robustness on damaged and rescaled FAUST_r pairs (prints figures; not a test).

For each pair, both meshes are damaged the way real exports are: 1% of the faces
listed twice, 0.5% of the faces collapsed to their centroid (zero area, three
coincident vertices) and one floating component (a small sphere beside the body,
its vertices appended after the body's, so ground truth carries over by index).
The damaged pair is matched with the default preset and its error compared with
the clean pair's. Map entries that land on the floating component are counted
and scored at the geodesic diameter of the target (the worst possible error).
Then the clean source is scaled by 1e-3 and 1e3 (and translated) and the share of
vertices whose match differs from the clean map is printed.

    python benchmarks/perturbed.py [--data ../shared/data] [--pairs 080-081 082-083 ...]
"""

import argparse
import os
import sys
import time

import numpy as np

import sfop
from sfop.evaluate import Geodesics
from sfop.geometry import icosphere

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402


def damage(V, F, rng):
    """(V', F'): duplicated and collapsed faces plus a floating sphere; the first
    len(V) vertices keep their index."""
    m = len(F)
    V = V.copy()
    for f in F[rng.choice(m, m // 200, replace=False)]:
        V[f] = V[f].mean(axis=0)
    F = np.vstack([F, F[rng.choice(m, m // 100, replace=False)]])
    Vs, Fs = icosphere(2)
    size = np.ptp(V, axis=0).max()
    Vs = 0.03 * size * Vs + V.max(axis=0) + 0.1 * size
    return np.vstack([V, Vs]), np.vstack([F, Fs + len(V)])


def error(p2p, geo, ga, gb, n_body, diameter):
    """Mean error x100 (sqrt-area of the clean target) and the entries off the body."""
    got = p2p[ga]
    off = got >= n_body
    d = np.full(len(ga), diameter)
    ok = ~off
    d[ok] = geo.pair_distances(gb[ok], got[ok])
    return 100 * d.mean() / np.sqrt(geo.area), int(off.sum())


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=harness.DATA)
    ap.add_argument("--pairs", nargs="+", default=["080-081", "082-090", "085-097", "091-099"])
    args = ap.parse_args()
    root = os.path.join(args.data, "FAUST_r")
    if not os.path.isdir(root):
        sys.exit(f"no FAUST_r under {args.data}")
    rng = np.random.default_rng(0)
    print(
        "| pair | clean error | damaged error | ratio | entries on the floating part | "
        "map differs, x1e-3 | map differs, x1e3 |"
    )
    print("|---|---|---|---|---|---|---|")
    ratios = []
    for spec in args.pairs:
        a, b = (f"tr_reg_{x}" for x in spec.split("-"))
        (Va, Fa), (Vb, Fb) = (sfop.read_mesh(os.path.join(root, "off", n + ".off")) for n in (a, b))
        ga = sfop.read_ground_truth(os.path.join(root, "corres", a + ".vts"))[:, 0]
        gb = sfop.read_ground_truth(os.path.join(root, "corres", b + ".vts"))[:, 0]
        geo = Geodesics(Vb, Fb)
        diam = geo.diameter()
        t = time.perf_counter()
        clean = sfop.match((Va, Fa), (Vb, Fb)).p2p
        tc = time.perf_counter() - t
        e_clean, _ = error(clean, geo, ga, gb, len(Vb), diam)
        t = time.perf_counter()
        dmg = sfop.match(damage(Va, Fa, rng), damage(Vb, Fb, rng)).p2p
        td = time.perf_counter() - t
        e_dmg, n_off = error(dmg[: len(Va)], geo, ga, gb, len(Vb), diam)
        differ = []
        for s in (1e-3, 1e3):
            m = sfop.match((Va * s + [5.0, -2.0, 1.0], Fa), (Vb, Fb)).p2p
            differ.append(100 * np.mean(m != clean))
        ratios.append(e_dmg / e_clean)
        print(
            f"| {a} -> {b} | {e_clean:.3f} ({tc:.1f} s) | {e_dmg:.3f} ({td:.1f} s) | {e_dmg / e_clean:.3f} | "
            f"{n_off} of {len(ga)} | {differ[0]:.3f}% | {differ[1]:.3f}% |",
            flush=True,
        )
    print(f"worst damaged/clean ratio {max(ratios):.3f}")


if __name__ == "__main__":
    main()
