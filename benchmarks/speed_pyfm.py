"""Speed against pyFM, side by side on the same FAUST_r pairs (prints figures).

For each pair, two fresh processes, each timed from process start to map written
(wall time and peak resident memory, from /usr/bin/time):
  - pyFM (`pip install pyfmaps`): TriMesh.process(k=200), WKS (100 energies, every
    5th kept), fit with the orientation term at K=(50, 50), ZoomOut 50 -> 200
    (step 10), point map;
  - `sfop match` with each preset asked for (cold: no cache), and again with a
    warm `--cache`.
All maps are scored with `sfop eval` (heat-method geodesics, x100 / sqrt(area)).

    python benchmarks/speed_pyfm.py [--data ../shared/data] [--pairs 3] [--presets default fast]
"""

import argparse
import os
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))

PYFM = r"""
import sys, numpy as np
import sfop
from pyFM.mesh import TriMesh
from pyFM.functional import FunctionalMapping
a, b, out = sys.argv[1:4]
Va, Fa = sfop.read_mesh(a); Vb, Fb = sfop.read_mesh(b)
m1 = TriMesh(Vb, Fb, area_normalize=True)     # pyFM's p2p_21 maps mesh2 -> mesh1
m2 = TriMesh(Va, Fa, area_normalize=True)
fm = FunctionalMapping(m1, m2)
fm.preprocess(n_descr=100, descr_type="WKS", subsample_step=5, k_process=200, k_descr=128)
fm.fit(K=(50, 50), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=1e0)
fm.zoomout_refine(nit=15, step=10)
np.savetxt(out, fm.get_p2p(), fmt="%d")
"""


def timed(cmd):
    """Run cmd under /usr/bin/time; returns (wall seconds, peak RSS in MB)."""
    with tempfile.NamedTemporaryFile("r", suffix=".time") as fh:
        subprocess.run(
            ["/usr/bin/time", "-o", fh.name, "-f", "%e %M"] + cmd, check=True, stdout=subprocess.DEVNULL
        )
        wall, kb = fh.read().split()[-2:]
    return float(wall), float(kb) / 1024.0


def evaluate(a, b, m, corres):
    out = subprocess.run(
        ["sfop", "eval", a, b, m, "--gt-a", corres(a), "--gt-b", corres(b)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return float(out.split()[3])


def main():
    ap = argparse.ArgumentParser(description="sfop vs pyFM speed")
    ap.add_argument("--data", default=os.path.join(HERE, "..", "..", "shared", "data"))
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--presets", nargs="+", default=["default"])
    args = ap.parse_args()
    off = os.path.join(args.data, "FAUST_r", "off")
    corres = lambda p: os.path.join(args.data, "FAUST_r", "corres", os.path.basename(p)[:-4] + ".vts")  # noqa: E731
    pairs = [(f"tr_reg_{80 + i:03d}", f"tr_reg_{90 + i:03d}") for i in range(args.pairs)]
    print(
        "| pair | pyFM s | pyFM MB | pyFM err | preset | sfop cold s | sfop MB | sfop err | speed-up "
        "| sfop warm s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|")
    tmp = tempfile.mkdtemp()
    for a, b in pairs:
        pa, pb = os.path.join(off, a + ".off"), os.path.join(off, b + ".off")
        m1 = os.path.join(tmp, "pyfm.txt")
        tp, mp = timed([sys.executable, "-c", PYFM, pa, pb, m1])
        ep = evaluate(pa, pb, m1, corres)
        cache = os.path.join(tmp, "cache")
        subprocess.run(["sfop", "prepare", pa, pb, "--cache", cache], check=True)
        for preset in args.presets:
            m2 = os.path.join(tmp, f"sfop_{preset}.txt")
            ts, ms = timed(["sfop", "match", pa, pb, "-o", m2, "--force", "--preset", preset])
            tw, _ = timed(
                ["sfop", "match", pa, pb, "-o", m2 + ".w", "--cache", cache, "--force", "--preset", preset]
            )
            es = evaluate(pa, pb, m2, corres)
            print(
                f"| {a}-{b} | {tp:.1f} | {mp:.0f} | {ep:.2f} | {preset} | {ts:.1f} | {ms:.0f} | "
                f"{es:.2f} | {tp / ts:.1f}x | {tw:.1f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
