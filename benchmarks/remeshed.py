"""Cross-discretization accuracy: FAUST bodies meshed another way (prints figures; not a test).

    python benchmarks/remeshed.py --kinds to_faust --policies iso qes mc dense cloud --pairs 10
    python benchmarks/remeshed.py --kinds between from_faust --policies iso qes mc dense --pairs 10
    python benchmarks/remeshed.py --kinds within --policies mixed mixedend --pairs 10
    python benchmarks/remeshed.py --kinds to_faust from_faust within --policies cloud --pairs 10

Three kinds of fixed, seeded pairs (different poses always):
- ``to_faust``: a remeshed pose (``FAUST_remeshed/POLICY/tr_reg_POLICY_NNN.ply``; for
  ``cloud`` a point cloud) -> another pose of FAUST_r (``FAUST_r/off/tr_reg_MMM.off``);
- ``between``: a pose of one policy -> another pose of another policy (POLICY is the
  source's; the target's policy is drawn among the others);
- ``from_faust``: a FAUST_r pose -> another pose of the policy;
- ``within``: a pose of the policy -> another pose of the same policy.
Ground truth through the template labels (``X.txt``, 0-based template vertex per
vertex) and FAUST_r's ``sampleID.vts``: vertex i of a remeshed shape, labelled t,
corresponds to vertex ``Y.vts[k] - 1`` of FAUST_r shape Y where ``sampleID[k] - 1 == t``,
and to the (first) vertex labelled t of another remeshed shape. The error is the mean
geodesic error x100 on the target (heat-method geodesics, sqrt-area), as in
``benchmarks/accuracy.py``; on a remeshed target, on its working mesh (small components
and welded vertices as sfop matches it); on a point-cloud target (``cloud`` or a
``benchmarks/variants.py`` cloud kind, with ``from_faust`` or ``within``), on the
FAUST_r mesh of the same pose, each point of the cloud standing for the FAUST_r vertex
of its template label (or of the nearest point that has one). Seconds are the whole
``sfop.match`` (both spectra included), pairs one after another. Writes ``benchmarks/results/NAME.json``.
"""

import argparse
import os
import sys
import time

import numpy as np  # noqa: E402

import sfop  # noqa: E402
from sfop.evaluate import geodesic_error  # noqa: E402
from sfop.repair import repair_mesh  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import harness  # noqa: E402

POSES = [f"{i:03d}" for i in range(80, 100)]


POLICIES = ("iso", "qes", "mc", "dense")  # the default policies, and the targets of ``between``
MIXED = ("mixed", "mixedend")  # resolution varying across the body (FAUST_remeshed README)
KINDS = ("to_faust", "between", "from_faust", "within")


def pairs_for(policy, n, seed, kind="to_faust"):
    """n fixed (source pose, target pose) pairs with different poses, for one policy;
    for ``between`` (source pose, target pose, target policy)."""
    salt = sum(map(ord, policy)) + (0 if kind == "to_faust" else 1000 * (KINDS.index(kind)))
    rng = np.random.default_rng([seed, salt])
    out = []
    while len(out) < n:
        p, q = rng.choice(POSES, 2, replace=False)
        pair = (str(p), str(q))
        if kind == "between":
            pair += (str(rng.choice([x for x in POLICIES if x != policy])),)
        if pair not in out:
            out.append(pair)
    return out


def mesh_path(data, policy, pose):
    """The file of one pose: FAUST_r for policy "faust", else FAUST_remeshed."""
    if policy == "faust":
        return os.path.join(data, "FAUST_r", "off", f"tr_reg_{pose}.off")
    return os.path.join(data, "FAUST_remeshed", policy, f"tr_reg_{policy}_{pose}.ply")


def labels_of(data, policy, pose):
    """Template vertex per vertex of a shape (FAUST_r: -1 where sampleID has none)."""
    if policy != "faust":
        path = os.path.join(data, "FAUST_remeshed", policy, f"tr_reg_{policy}_{pose}.txt")
        return np.loadtxt(path, dtype=np.int64)
    corres = os.path.join(data, "FAUST_r", "corres")
    sample = sfop.read_ground_truth(os.path.join(corres, "sampleID.vts"))[:, 0]
    yk = sfop.read_ground_truth(os.path.join(corres, f"tr_reg_{pose}.vts"))[:, 0]
    out = np.full(len(sfop.read_mesh(mesh_path(data, "faust", pose))[0]), -1)
    out[yk] = sample
    return out


def correspondences(data, pa, a, pb, b):
    """(idx on the source, idx on the target): vertices sharing a template label."""
    if pb == "faust":
        return ground_truth(data, pa, a, b)  # every sampleID row, also on shared FAUST_r vertices
    la, lb = labels_of(data, pa, a), labels_of(data, pb, b)
    first = np.full(max(la.max(), lb.max()) + 1, -1)
    valid = np.flatnonzero(lb >= 0)
    first[lb[valid[::-1]]] = valid[::-1]  # the first vertex of b with each label
    ia = np.flatnonzero((la >= 0) & (first[np.maximum(la, 0)] >= 0))
    return ia, first[la[ia]]


def ground_truth(data, policy, p, q):
    """(idx on the remeshed source, idx on the FAUST_r target) from the template labels."""
    labels = np.loadtxt(
        os.path.join(data, "FAUST_remeshed", policy, f"tr_reg_{policy}_{p}.txt"), dtype=np.int64
    )
    corres = os.path.join(data, "FAUST_r", "corres")
    sample = sfop.read_ground_truth(os.path.join(corres, "sampleID.vts"))[:, 0]  # row k -> template vertex
    yk = sfop.read_ground_truth(os.path.join(corres, f"tr_reg_{q}.vts"))[:, 0]  # row k -> vertex of Y
    row_of = np.full(max(sample.max(), labels.max()) + 1, -1)
    row_of[sample] = np.arange(len(sample))
    rows = np.where(labels >= 0, row_of[np.maximum(labels, 0)], -1)  # -1: no label (an outlier)
    ia = np.flatnonzero(rows >= 0)
    return ia, yk[rows[ia]]


def cloud_vertices(data, policy, pose):
    """(cloud point -> FAUST_r vertex of the same pose, the FAUST_r mesh path): through the
    template labels; a point whose label FAUST_r lacks takes its nearest labelled point's."""
    from scipy.spatial import cKDTree

    P = sfop.read_point_cloud(mesh_path(data, policy, pose))[0]
    ic, iv = ground_truth(data, policy, pose, pose)
    out = np.full(len(P), -1)
    out[ic] = iv
    miss = np.flatnonzero(out < 0)
    out[miss] = out[ic[cKDTree(P[ic]).query(P[miss])[1]]]
    return out, mesh_path(data, "faust", pose)


def run_pair(job):
    data, kind, pa, a, pb, b, preset, laplacian = job
    src, tgt = mesh_path(data, pa, a), mesh_path(data, pb, b)
    t = time.perf_counter()
    res = sfop.match(src, tgt, preset, laplacian=laplacian)
    sec = time.perf_counter() - t
    ia, ib = correspondences(data, pa, a, pb, b)
    if pb.startswith("cloud"):  # geodesics on the FAUST_r mesh of the target's pose
        via, path = cloud_vertices(data, pb, b)
        V, F = sfop.read_mesh(path)
        err = 100 * geodesic_error(via[res.p2p], V, F, ia, via[ib]).mean
        return kind, pa, a, pb, b, len(res.p2p), err, sec, bool(res.unsure)
    # geodesics on the target's working mesh (welded, small components left out), where
    # its heat method is well posed; input vertices reach it through the repair record
    Vw, Fw, rep = repair_mesh(*sfop.read_mesh(tgt), name=tgt)
    near = rep.nearest
    err = 100 * geodesic_error(near[res.p2p], Vw, Fw, ia, near[ib]).mean
    return kind, pa, a, pb, b, len(res.p2p), err, sec, bool(res.unsure)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=harness.DATA)
    ap.add_argument(
        "--policies",
        nargs="+",
        default=list(POLICIES),
        help="also mixed, mixedend and cloud (not with between)",
    )
    ap.add_argument("--kinds", nargs="+", default=["to_faust"], choices=KINDS)
    ap.add_argument("--pairs", type=int, default=10, help="pairs per policy")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preset", default="default")
    ap.add_argument("--name", default="remeshed", help="results file name")
    ap.add_argument(
        "--laplacian", default="auto", help="operator of both shapes (see sfop match --laplacian)"
    )
    args = ap.parse_args()
    jobs = []
    for kind in args.kinds:
        for pol in args.policies:
            if pol.startswith("cloud") and kind == "between":
                continue  # between draws its targets among the mesh policies
            for pair in pairs_for(pol, args.pairs, args.seed, kind):
                p, q = pair[:2]
                pa, pb = {"to_faust": (pol, "faust"), "from_faust": ("faust", pol), "within": (pol, pol)}.get(
                    kind, (pol, pair[-1])
                )
                jobs.append((args.data, kind, pa, p, pb, q, args.preset, args.laplacian))
    meta = harness.stamp("python benchmarks/remeshed.py " + " ".join(sys.argv[1:]))
    print(f"# {meta['date']}, {meta['commit']}, preset {args.preset}, seed {args.seed}, {len(jobs)} pairs")
    results = map(run_pair, jobs)  # one pair after another, as a user's script runs them
    per, records = {}, []
    for kind, pa, a, pb, b, n, err, sec, unsure in results:
        group = f"{kind} {pb if kind == 'from_faust' else pa}"
        print(
            f"{group}: {pa} {a} -> {pb} {b} ({n} vertices): {err:.2f} ({sec:.1f} s)"
            + (" unsure" if unsure else ""),
            file=sys.stderr,
            flush=True,
        )
        per.setdefault(group, ([], []))
        per[group][0].append(err)
        per[group][1].append(sec)
        records.append(
            {
                "set": group,
                "source": f"{pa} {a}",
                "target": f"{pb} {b}",
                "vertices": n,
                "error": round(err, 3),
                "seconds": round(sec, 2),
                "unsure": unsure,
            }
        )
    groups = {g: harness.summary(e, s) for g, (e, s) in per.items()}
    harness.print_groups(groups)
    print("#", harness.write_results(args.name, meta, groups, records))


if __name__ == "__main__":
    main()
