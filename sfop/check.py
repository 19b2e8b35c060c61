"""Mesh check: the facts that decide whether a mesh is fit for matching."""

import numpy as np

from . import io
from .cloud import outlying_points, validate_cloud
from .constants import COMPONENT_KEEP, NEGATIVE_WEIGHTS_NOTE, PART_BOUNDARY
from .errors import MeshError
from .geometry import component_labels, edge_table, face_areas, first_copies, pair_components, prescale
from .partial import boundary_ratio
from .repair import component_area_shares, repeats_vertex, weld_classes
from .spectrum import laplacian, negative_weight_share


def mesh_report(V, F):
    """A dict of mesh statistics and problems; ``report["fit"]`` is True when sfop can match it.

    V (n, 3) float, F (m, 3) int (as read, not validated).
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    n, m = len(V), len(F)
    r = {"vertices": n, "faces": m}
    finite = np.isfinite(V).all(axis=1)
    in_range = ((F >= 0) & (F < n)).all(axis=1) if m else np.zeros(0, bool)
    r["non_finite_vertices"] = int((~finite).sum())
    r["faces_out_of_range"] = int((~in_range).sum())
    Fv = F[in_range]
    used = np.zeros(n, bool)
    used[Fv.ravel()] = True
    r["unreferenced_vertices"] = int((~used).sum())
    repeat = repeats_vertex(Fv)
    Vs = np.where(finite[:, None], V, 0.0)
    if finite.any():  # O(1) units so that areas neither overflow nor underflow
        P, _, s0 = prescale(Vs[finite])
        Vs = np.zeros_like(Vs)
        Vs[finite] = P
    else:
        s0 = 1.0
    area = face_areas(Vs, Fv)
    tiny = area <= 1e-12 * max(area.mean() if len(area) else 0.0, 1e-300)
    r["degenerate_faces"] = int((repeat | tiny).sum())
    r["faces_repeating_a_vertex"] = int(repeat.sum())
    r["duplicated_vertices"] = int(n - len(np.unique(V[finite], axis=0)) - (~finite).sum()) if n else 0
    if r["duplicated_vertices"] and len(Fv) and finite.all():
        r["welded_vertices"] = int((weld_classes(V, Fv) != np.arange(n)).sum())
    else:
        r["welded_vertices"] = 0
    r["duplicated_faces"] = int(len(Fv) - len(np.unique(np.sort(Fv, axis=1), axis=0))) if len(Fv) else 0
    r["area"] = float(area.sum() * s0 * s0)
    good = Fv[~repeat]
    if len(good):
        edges, inv, counts = edge_table(good)
        r["edges"] = int(len(edges))
        r["boundary_edges"] = int((counts == 1).sum())
        r["non_manifold_edges"] = int((counts > 2).sum())
        bnd = edges[counts == 1]
        total = float(area.sum())  # a face repeating a vertex has no area
        r["boundary_ratio"] = round(boundary_ratio(Vs, good, bnd, total), 4) if total > 0 else 0.0
        if len(bnd):
            comp = pair_components(n, bnd)
            r["boundary_loops"] = int(len(np.unique(comp[np.unique(bnd.ravel())])))
        else:
            r["boundary_loops"] = 0
        # non-manifold vertices: the faces around a vertex form more than one fan
        mg = len(good)
        face_of = np.tile(np.arange(mg), 3)
        ends = np.concatenate([good[:, [0, 1]], good[:, [1, 2]], good[:, [2, 0]]])
        order = np.argsort(inv, kind="stable")
        i = np.flatnonzero(inv[order][1:] == inv[order][:-1])
        e1, e2 = order[i], order[i + 1]
        f1, f2 = face_of[e1], face_of[e2]
        links = []
        for end in (0, 1):  # corners of the shared edge's two end vertices, in both faces
            v = ends[e1, end]
            p1 = (good[f1] == v[:, None]).argmax(axis=1)
            p2 = (good[f2] == v[:, None]).argmax(axis=1)
            links.append(np.c_[f1 + mg * p1, f2 + mg * p2])
        links = np.concatenate(links)
        comp = pair_components(3 * mg, links)
        vert_of_corner = np.concatenate([good[:, 0], good[:, 1], good[:, 2]])
        fans = np.unique(np.c_[vert_of_corner, comp], axis=0)[:, 0]
        r["non_manifold_vertices"] = int((np.bincount(fans, minlength=n) > 1).sum())
        labels = component_labels(good, n)
        r["components"] = int(len(np.unique(labels)) - (~used).sum())  # unused vertices are not components
        shares = sorted(component_area_shares(Vs, good, labels)[1], reverse=True)
        r["component_area_shares"] = [round(float(x), 6) for x in shares]
        r["euler_characteristic"] = int(used.sum() - len(edges) + len(good))
    else:
        r.update(
            component_area_shares=[],
            edges=0,
            boundary_edges=0,
            non_manifold_edges=0,
            boundary_loops=0,
            boundary_ratio=0.0,
            non_manifold_vertices=0,
            components=0,
            euler_characteristic=0,
        )
    # problems: sfop refuses the mesh; repairs: sfop fixes them on a working copy and
    # maps the result back to every input vertex; warnings: matched as they are
    problems = []
    if n == 0 or m == 0:
        problems.append("empty mesh")
    for key, what in (
        ("non_finite_vertices", "vertices with non-finite coordinates"),
        ("faces_out_of_range", "faces with out-of-range indices"),
    ):
        if r[key]:
            problems.append(f"{r[key]} {what}")
    if n and m and not area.sum() > 1e-300:
        problems.append("zero total area")
    repairs = []
    for key, what in (
        ("welded_vertices", "duplicated vertices on a seam or collapsed edge (welded)"),
        ("faces_repeating_a_vertex", "faces that repeat a vertex (dropped)"),
        ("duplicated_faces", "duplicated faces (kept once)"),
        ("unreferenced_vertices", "unreferenced vertices (mapped like their nearest vertex)"),
    ):
        if r[key]:
            repairs.append(f"{r[key]} {what}")
    shares = np.asarray(r["component_area_shares"])
    small = shares < COMPONENT_KEEP * shares.max() if len(shares) else shares.astype(bool)
    if small.any():
        repairs.append(
            f"{int(small.sum())} small connected components ({100 * shares[small].sum():.3f}% of the area) "
            "left out of the matching (their vertices take the map of their nearest matched vertex)"
        )
    warnings = []
    touching = r["duplicated_vertices"] - r["welded_vertices"]
    if touching:
        warnings.append(f"{touching} coincident interior vertices (touching surfaces, kept apart)")
    zero_area = r["degenerate_faces"] - r["faces_repeating_a_vertex"]
    if zero_area:
        warnings.append(f"{zero_area} zero-area faces (robust Laplacian)")
    for key, what in (
        ("non_manifold_edges", "non-manifold edges"),
        ("non_manifold_vertices", "non-manifold vertices"),
        ("boundary_loops", "boundary loops"),
    ):
        if r[key]:
            warnings.append(f"{r[key]} {what}")
    if r["boundary_ratio"] > PART_BOUNDARY:
        warnings.append(
            f"a boundary of {r['boundary_ratio']:.2f} sqrt(area), above {PART_BOUNDARY}: a part of a shape "
            "(sfop matches whole shapes and says so when one side is a part)"
        )
    r["negative_cotangent_weights"] = 0.0
    if not problems and len(good):  # a positive total area: some face is not degenerate
        W, _ = laplacian(Vs, Fv[~(repeat | tiny)], "cotan")
        r["negative_cotangent_weights"] = round(negative_weight_share(W), 6)
        if r["negative_cotangent_weights"] > NEGATIVE_WEIGHTS_NOTE:
            warnings.append(
                f"{100 * r['negative_cotangent_weights']:.1f}% of the cotangent weights are negative "
                "(anisotropic triangles; try --laplacian delaunay)"
            )
    if r["components"] > 1:
        warnings.append(
            f"{r['components']} connected components (the largest {100 * shares[0]:.2f}% of the area)"
        )
    r["repairs"] = repairs
    r["problems"], r["warnings"] = problems, warnings
    r["fit"] = not problems
    return r


def cloud_report(V, N=None):
    """The :func:`mesh_report` of a point cloud: points, normals, repeats, outlying points
    (:func:`sfop.cloud.outlying_points`, left out when matched), problems, fit.

    V (n, 3), N (n, 3) or None, as read (not validated).
    """

    V = np.asarray(V, dtype=np.float64)
    r = {"points": len(V), "normals": N is not None}
    finite = np.isfinite(V).all(axis=1)
    r["repeated_points"] = int(finite.sum() - len(np.unique(V[finite], axis=0)))
    r["problems"] = []
    r["outlying_points"] = 0
    try:
        validate_cloud(V, N, name="cloud")
        r["outlying_points"] = int(outlying_points(V[first_copies(V)[0]]).sum())  # as when matched
    except MeshError as exc:
        r["problems"].append(str(exc).split(": ", 1)[1])
    try:
        import robust_laplacian  # noqa: F401
    except ImportError:
        r["problems"].append(
            "point clouds need robust-laplacian, missing from this installation: pip install robust-laplacian"
        )
    r["fit"] = not r["problems"]
    return r


def report_lines(path, r):
    """The text of a :func:`mesh_report` or :func:`cloud_report` ``r`` of file ``path``,
    as ``sfop check`` prints it: a list of lines."""
    verdict = "fit for matching" if r["fit"] else "NOT fit for matching: " + "; ".join(r["problems"])
    if "points" in r:
        normals = "normals from the file" if r["normals"] else "no normals (estimated when matched)"
        head = (
            f"{path}: point cloud, {r['points']} points, {normals}, repeated points "
            f"{r['repeated_points']}, outlying points {r['outlying_points']}"
        )
        return [head, f"  {verdict}"]
    lines = [
        f"{path}: {r['vertices']} vertices, {r['faces']} faces, {r['edges']} edges, "
        f"{r['components']} component(s), Euler characteristic {r['euler_characteristic']}, "
        f"area {r['area']:.6g}",
        f"  boundary loops {r['boundary_loops']}, non-manifold edges {r['non_manifold_edges']}, "
        f"non-manifold vertices {r['non_manifold_vertices']}, duplicated faces "
        f"{r['duplicated_faces']}, duplicated vertices {r['duplicated_vertices']}, degenerate "
        f"faces {r['degenerate_faces']}, unreferenced vertices {r['unreferenced_vertices']}",
    ]
    if r["repairs"]:
        lines.append(
            f"  repaired on a working copy (the map keeps every input vertex): {'; '.join(r['repairs'])}"
        )
    lines.append(f"  {verdict}" + (f" (note: {'; '.join(r['warnings'])})" if r["warnings"] else ""))
    return lines


def report(path):
    """:func:`mesh_report` or :func:`cloud_report` of a file, read without validation."""
    if io.is_point_cloud(path):
        return cloud_report(*io.read_point_cloud(path, validate=False))
    return mesh_report(*io.read_mesh(path, validate=False))
