"""Speed against pyFM, side by side on the same FAUST_r pairs (prints figures).

For each pair, fresh processes run one after the other (alternately, so that the
machine's state is shared), each timed from process start to map written (wall
time and peak resident memory, from /usr/bin/time):
  - pyFM (`pip install pyfmaps`): TriMesh.process(k=200), WKS (100 energies, every
    5th kept), fit with the orientation term at K=(50, 50), ZoomOut 50 -> 200 with
    each step asked for (1: ZoomOut's published protocol, 150 iterations; 10: 15),
    the point map read from the refined map (pyfmaps 1.3's ``zoomout_refine`` returns
    it and leaves the fitted map in place: until 2026-12-15 this script wrote the map
    of the fit, without ZoomOut);
  - `sfop match` with each preset asked for (cold: no cache), and again with a
    warm `--cache`; the `sfop` script of this interpreter's environment, so that
    neither side pays a version manager's shim (pyenv's: ~0.1 s a run).
All maps are scored with `sfop eval` (heat-method geodesics, x100 / sqrt(area)),
so that the table reads as accuracy against time.

    python benchmarks/speed_pyfm.py [--data ../shared/data] [--pairs 080-090 081-097]
        [--pyfm-steps 1 10] [--presets default fast] [--repeats 3]

With --repeats N each method runs N times per pair, the methods taking turns, and
the table gives the median seconds (the largest peak memory); each method's error
is that of its last run (every run of a method gives the same map).
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402

# the console script of this interpreter's environment, as pyFM runs on sys.executable: a
# `sfop` found on PATH may be a version manager's shim (pyenv's adds ~0.1 s to each run)
_HERE_SFOP = os.path.join(os.path.dirname(sys.executable), "sfop")
SFOP = _HERE_SFOP if os.access(_HERE_SFOP, os.X_OK) else "sfop"

PYFM = r"""
import sys, numpy as np
import sfop
from pyFM.mesh import TriMesh
from pyFM.functional import FunctionalMapping
a, b, out = sys.argv[1:4]  # then the ZoomOut step
Va, Fa = sfop.read_mesh(a); Vb, Fb = sfop.read_mesh(b)
m1 = TriMesh(Vb, Fb, area_normalize=True)     # pyFM's p2p_21 maps mesh2 -> mesh1
m2 = TriMesh(Va, Fa, area_normalize=True)
fm = FunctionalMapping(m1, m2)
fm.preprocess(n_descr=100, descr_type="WKS", subsample_step=5, k_process=200, k_descr=128)
fm.fit(K=(50, 50), w_descr=1e0, w_lap=1e-2, w_dcomm=1e-1, w_orient=1e0)
step = int(sys.argv[4])
# pyfmaps 1.3 returns the refined map and leaves fm.FM_12 as fitted: pass it on
FM = fm.zoomout_refine(nit=150 // step, step=step)
np.savetxt(out, fm.get_p2p(FM=FM), fmt="%d")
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
        [SFOP, "eval", a, b, m, "--gt-a", corres(a), "--gt-b", corres(b)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return float(out.split()[3])


def main():
    ap = argparse.ArgumentParser(description="sfop vs pyFM speed")
    ap.add_argument("--data", default=harness.DATA)
    ap.add_argument(
        "--pairs",
        nargs="+",
        default=["080-090", "081-091", "081-097"],
        help="FAUST_r pairs as SOURCE-TARGET numbers",
    )
    ap.add_argument("--pyfm-steps", type=int, nargs="*", default=[1, 10])
    ap.add_argument("--presets", nargs="+", default=["default"])
    ap.add_argument(
        "--repeats",
        type=int,
        default=1,
        help="runs of each method per pair, taking turns; the table gives medians",
    )
    ap.add_argument("--name", default="speed_pyfm", help="results file name")
    args = ap.parse_args()
    off = os.path.join(args.data, "FAUST_r", "off")
    corres = lambda p: os.path.join(args.data, "FAUST_r", "corres", os.path.basename(p)[:-4] + ".vts")  # noqa: E731
    meta = harness.stamp("python benchmarks/speed_pyfm.py " + " ".join(sys.argv[1:]))
    table = harness.Table(["pair", "method", "cold s", "MB", "error", "warm s"])
    tmp = tempfile.mkdtemp()
    for pair in args.pairs:
        a, b = (f"tr_reg_{int(x):03d}" for x in pair.split("-"))
        pa, pb = os.path.join(off, a + ".off"), os.path.join(off, b + ".off")
        cache = os.path.join(tmp, f"cache_{a}_{b}")
        subprocess.run([SFOP, "prepare", pa, pb, "--cache", cache, "-q"], check=True)
        runs = {}  # method -> [(cold s, MB, warm s)], one per repeat, the methods alternating
        for _ in range(max(1, args.repeats)):
            for step in args.pyfm_steps:
                m = os.path.join(tmp, f"pyfm{step}.txt")
                runs.setdefault(("pyFM", step, m), []).append(
                    timed([sys.executable, "-c", PYFM, pa, pb, m, str(step)]) + (None,)
                )
            for preset in args.presets:
                m = os.path.join(tmp, f"sfop_{preset}.txt")
                cold = timed([SFOP, "match", pa, pb, "-o", m, "--force", "--preset", preset, "-q"])
                warm, _ = timed(
                    [
                        SFOP,
                        "match",
                        pa,
                        pb,
                        "-o",
                        m + ".w",
                        "--cache",
                        cache,
                        "--force",
                        "--preset",
                        preset,
                        "-q",
                    ]
                )
                runs.setdefault(("sfop", preset, m), []).append(cold + (warm,))
        for (tool, what, m), rows in runs.items():
            cold, mb = statistics.median(r[0] for r in rows), max(r[1] for r in rows)
            warm = "" if tool == "pyFM" else f"{statistics.median(r[2] for r in rows):.1f}"
            name = f"pyFM ZoomOut step {what}" if tool == "pyFM" else f"sfop {what}"
            table.add(
                f"{a}-{b}", name, f"{cold:.1f}", f"{mb:.0f}", f"{evaluate(pa, pb, m, corres):.2f}", warm
            )
    table.write(args.name, meta)


if __name__ == "__main__":
    main()
