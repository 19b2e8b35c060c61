"""Maps of a fixed set of pairs, one of each kind, to compare two versions of sfop byte
for byte (prints which maps differ; not a test).

    python benchmarks/identical.py --out DIR [--against DIR0] [--jobs 2] [--cache DIR]

The pairs cover every kind of start and step of the contest: FAUST_r (easy pairs, the
reverse direction, a mirrored hand, the dense retry, torn parts), TOSCA_r Isometric,
each FAUST_remeshed policy onto FAUST_r and between policies, a point cloud on either
side, FAUST_a (bodies turned front to back), and landmarks (TOSCA_r nonIsometric with
five under the ``nonisometric`` preset, FAUST_r with one). Each pair runs
``sfop.match`` with the default preset (a spectrum cache with ``--cache``) and writes
``OUT/NAME.txt`` (the map file ``sfop match -o`` writes), ``OUT/NAME.json`` (its report
without the timings: hypotheses, doubts, confidence) and ``OUT/seconds.json``. With
``--against``, every map and report is compared with the same file there: those that
differ are listed, and the exit status is 1 when a map does.
"""

import argparse
import filecmp
import json
import os
import sys
import time

import numpy as np

import sfop
from sfop.io import read_ground_truth, write_map
from sfop.parallel import parallel_map

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402
from landmarks import landmarks_of  # noqa: E402

FR, FA, FM, TI, TN = (
    "FAUST_r/off",
    "FAUST_a/off",
    "FAUST_remeshed",
    "TOSCA_r/Isometric",
    "TOSCA_r/nonIsometric",
)


def faust_r(i):
    return f"{FR}/tr_reg_{i:03d}.off"


def faust_a(i):
    return f"{FA}/tr_reg_{i:03d}.off"


def remeshed(policy, i):
    return f"{FM}/{policy}/tr_reg_{policy}_{i:03d}.ply"


# (name, source, target, landmarks: (count, corres folder) or None, preset)
PAIRS = [
    ("faust_r_080_090", faust_r(80), faust_r(90), None, "default"),
    ("faust_r_080_097", faust_r(80), faust_r(97), None, "default"),
    ("faust_r_080_094", faust_r(80), faust_r(94), None, "default"),
    ("faust_r_082_094", faust_r(82), faust_r(94), None, "default"),
    ("faust_r_087_094", faust_r(87), faust_r(94), None, "default"),
    ("faust_r_088_094", faust_r(88), faust_r(94), None, "default"),
    ("tosca_cat0_cat4", f"{TI}/off/cat0.off", f"{TI}/off/cat4.off", None, "default"),
    ("tosca_david0_david10", f"{TI}/off/david0.off", f"{TI}/off/david10.off", None, "default"),
    ("iso_081_faust_r_090", remeshed("iso", 81), faust_r(90), None, "default"),
    ("qes_085_faust_r_093", remeshed("qes", 85), faust_r(93), None, "default"),
    ("mc_092_dense_089", remeshed("mc", 92), remeshed("dense", 89), None, "default"),
    ("dense_081_qes_092", remeshed("dense", 81), remeshed("qes", 92), None, "default"),
    ("mixed_094_099", remeshed("mixed", 94), remeshed("mixed", 99), None, "default"),
    ("mixedend_087_086", remeshed("mixedend", 87), remeshed("mixedend", 86), None, "default"),
    ("cloud_083_faust_r_091", remeshed("cloud", 83), faust_r(91), None, "default"),
    ("faust_r_084_cloud_096", faust_r(84), remeshed("cloud", 96), None, "default"),
    ("faust_a_088_092", faust_a(88), faust_a(92), None, "default"),
    ("faust_a_098_099", faust_a(98), faust_a(99), None, "default"),
    ("faust_a_084_096", faust_a(84), faust_a(96), None, "default"),
    ("faust_a_082_087", faust_a(82), faust_a(87), None, "default"),
    (
        "gorilla01_man02_5lm",
        f"{TN}/off/8_gorilla_01.off",
        f"{TN}/off/8_man_02.off",
        (5, f"{TN}/corres"),
        "nonisometric",
    ),
    ("faust_r_082_094_1lm", faust_r(82), faust_r(94), (1, "FAUST_r/corres"), "default"),
]


def landmarks(data, source, target, spec):
    """The pair's landmarks from the ground truth (``benchmarks/landmarks.py``'s pick)."""
    if spec is None:
        return None
    count, corres = spec
    stem = lambda p: os.path.splitext(os.path.basename(p))[0]  # noqa: E731
    ga = read_ground_truth(os.path.join(data, corres, stem(source) + ".vts"))[:, 0]
    gb = read_ground_truth(os.path.join(data, corres, stem(target) + ".vts"))[:, 0]
    Va, _ = sfop.read_mesh(os.path.join(data, source))
    return landmarks_of(Va, ga, gb, count)


def run_pair(job):
    (name, source, target, lm, preset), data, out, cache = job
    t = time.perf_counter()
    res = sfop.match(
        os.path.join(data, source),
        os.path.join(data, target),
        filters=preset,
        cache_dir=cache,
        landmarks=landmarks(data, source, target, lm),
    )
    seconds = time.perf_counter() - t
    write_map(os.path.join(out, name + ".txt"), np.asarray(res.p2p))
    report = {k: v for k, v in res.report().items() if k != "timings"}
    with open(os.path.join(out, name + ".json"), "w") as fh:
        json.dump(report, fh, indent=1, sort_keys=True)
    return name, round(seconds, 2)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=harness.DATA)
    ap.add_argument("--out", required=True)
    ap.add_argument("--against", default=None, help="a folder of maps from another version")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--cache", default=None)
    ap.add_argument("--only", nargs="*", default=None, help="pair names (default: all)")
    args = ap.parse_args()
    harness.require(args.data)
    os.makedirs(args.out, exist_ok=True)
    pairs = [p for p in PAIRS if args.only is None or p[0] in args.only]
    jobs = [(p, args.data, args.out, args.cache) for p in pairs]
    seconds = dict(parallel_map(run_pair, jobs, args.jobs))
    with open(os.path.join(args.out, "seconds.json"), "w") as fh:
        json.dump(seconds, fh, indent=1)
    for name, s in seconds.items():
        print(f"{name}: {s:.1f} s")
    if args.against:
        differ = {}
        for ext in (".txt", ".json"):
            differ[ext] = [
                p[0]
                for p in pairs
                if not filecmp.cmp(
                    *(os.path.join(d, p[0] + ext) for d in (args.out, args.against)), shallow=False
                )
            ]
        print(f"{len(pairs) - len(differ['.txt'])} of {len(pairs)} maps identical to {args.against}")
        for name in differ[".txt"]:
            print(f"map differs: {name}")
        for name in differ[".json"]:
            print(f"report differs: {name}")
        sys.exit(1 if differ[".txt"] else 0)


if __name__ == "__main__":
    main()
