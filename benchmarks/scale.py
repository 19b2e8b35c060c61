"""Scale curve: a FAUST_r pair and its Loop subdivisions (prints figures).

tr_reg_080 -> tr_reg_081, each subdivided 0..L times with libigl's Loop scheme
(about 5K, 20K, 80K, 320K vertices). Subdivision keeps the original vertices
first, so the FAUST_r ground truth carries over by index. Each size: `sfop match`
(default preset, cold, process start to map written) under /usr/bin/time for wall
time and peak memory, then `sfop eval` on the original ground-truth points. With
``--jobs`` above 1 the second shape is prepared in a forked worker: the memory
column is then the sum of the main process's peak and the worker's (an upper
bound of what both held at once), from the worker's peak that `sfop match -v` logs.
Error depends on the mesh it is measured on (heat-method geodesics on a finer mesh
are longer), so each level also scores the level-0 map on that level's target
mesh ("5K map here"): the loss that comes from matching at this size is the
difference between the two error columns.

    python benchmarks/scale.py [--data ../shared/data] [--levels 0 1 2] [--gt-every 5]
        [--pair tr_reg_081 tr_reg_097] [--jobs 1]
"""

import argparse
import os
import re
import subprocess
import sys
import tempfile

import igl
import numpy as np

import sfop

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402


def write_off(path, V, F):
    with open(path, "w") as fh:
        fh.write(f"OFF\n{len(V)} {len(F)} 0\n")
        np.savetxt(fh, V, fmt="%.7f")
        np.savetxt(fh, np.c_[np.full(len(F), 3), F], fmt="%d")


def error(a, b, m, gts):
    """Mean geodesic error x100 of map file m (a -> b) on ground-truth files gts, by `sfop eval`."""
    ev = subprocess.run(
        ["sfop", "eval", a, b, m, "--gt-a", gts[0], "--gt-b", gts[1]],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return float(ev.split()[3])


def main():
    ap = argparse.ArgumentParser(description="sfop scale curve")
    ap.add_argument("--data", default=harness.DATA)
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument(
        "--gt-every",
        type=int,
        default=1,
        help="evaluate on every N-th ground-truth point (the same points at every level)",
    )
    ap.add_argument("--pair", nargs=2, default=["tr_reg_080", "tr_reg_081"], help="FAUST_r stems")
    ap.add_argument("--jobs", default="auto", help="`sfop match --jobs` (processes for the two spectra)")
    ap.add_argument("--name", default="scale", help="results file name")
    args = ap.parse_args()
    root = os.path.join(args.data, "FAUST_r")
    tmp = tempfile.mkdtemp()
    meta = harness.stamp("python benchmarks/scale.py " + " ".join(sys.argv[1:]))
    table = harness.Table(["vertices (a / b)", "wall s", "peak MB", "error x100", "5K map here x100"])
    base = None  # (level-0 a path, its map), when level 0 is run
    for level in sorted(args.levels):
        paths = []
        for name in args.pair:
            V, F = sfop.read_mesh(os.path.join(root, "off", name + ".off"))
            if level:
                V, F = igl.loop(V, F, level)
            p = os.path.join(tmp, f"{name}_{level}.off")
            write_off(p, V, F)
            paths.append((p, len(V)))
        out = os.path.join(tmp, f"map_{level}.txt")
        tfile = os.path.join(tmp, "time.txt")
        run = subprocess.run(
            [
                "/usr/bin/time",
                "-o",
                tfile,
                "-f",
                "%e %M",
                "sfop",
                "match",
                paths[0][0],
                paths[1][0],
                "-o",
                out,
                "--force",
                "-v",
                "--jobs",
                args.jobs,
            ],
            check=True,
            stderr=subprocess.PIPE,
            text=True,
        )
        wall, kb = open(tfile).read().split()[-2:]
        worker = re.search(r"peak memory of the largest worker (\d+) MB", run.stderr)
        mb = float(kb) / 1024 + (float(worker.group(1)) if worker else 0.0)
        gts = []
        for name in args.pair:
            g = sfop.read_ground_truth(os.path.join(root, "corres", name + ".vts"))[:: args.gt_every, 0] + 1
            gts.append(os.path.join(tmp, f"{name}_every{args.gt_every}.vts"))
            np.savetxt(gts[-1], g, fmt="%d")
        if level == 0:
            base = (paths[0][0], out)
        here = f"{error(base[0], paths[1][0], base[1], gts):.2f}" if base else "-"
        err = f"{error(paths[0][0], paths[1][0], out, gts):.2f}"
        table.add(f"{paths[0][1]} / {paths[1][1]}", f"{float(wall):.1f}", f"{mb:.0f}", err, here)
    table.write(args.name, meta)


if __name__ == "__main__":
    main()
