"""Make the bad-mesh corpus: hand-made defects on a small procedural blob.

Every case is the same lobed surface as examples/a.off (642 vertices), damaged
in one way; ``expected.json`` states what sfop must do with it when matched to
``clean.off``: produce a map (one in-range index per input vertex) or stop with
a one-line error containing the given text. Generated, CC0.
Run: python tests/bad_meshes/make_corpus.py  (rewrites the .off files beside it)
"""

import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "examples"))
from make_pair import blob, fibonacci_sphere, icosphere, twist  # noqa: E402


def off_text(V, faces, header="OFF", colours=False, digits=8):
    lines = [header, f"{len(V)} {len(faces)} 0"]
    for v in V:
        extra = " 0.8 0.2 0.1 1.0" if colours else ""
        lines.append(" ".join(f"{x:.{digits}g}" for x in v) + extra)
    for f in faces:
        lines.append(f"{len(f)} " + " ".join(str(int(i)) for i in f))
    return "\n".join(lines) + "\n"


def lat_long_blob(n_lat=16, n_lon=24, cap="triangles"):
    """The blob on a latitude-longitude grid: quads, closed at the poles by
    triangle fans (``cap="triangles"``) or by one n-gon per pole (``"polygons"``)."""
    th = np.linspace(0, np.pi, n_lat + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    T, P = np.meshgrid(th, ph, indexing="ij")
    D = np.c_[(np.sin(T) * np.cos(P)).ravel(), (np.sin(T) * np.sin(P)).ravel(), np.cos(T).ravel()]
    idx = np.arange(len(D)).reshape(len(th), n_lon)
    faces = []
    for i in range(len(th) - 1):
        for j in range(n_lon):
            jn = (j + 1) % n_lon
            faces.append([idx[i, j], idx[i + 1, j], idx[i + 1, jn], idx[i, jn]])
    if cap == "triangles":
        top, bot = len(D), len(D) + 1
        D = np.vstack([D, [[0, 0, 1], [0, 0, -1]]])
        for j in range(n_lon):
            jn = (j + 1) % n_lon
            faces.append([top, idx[0, j], idx[0, jn]])
            faces.append([bot, idx[-1, jn], idx[-1, j]])
    else:
        faces.append(list(idx[0][::-1]))
        faces.append(list(idx[-1]))
    return blob(D), faces


def cases():
    rng = np.random.default_rng(7)
    V, F = icosphere(3)
    V = blob(V)
    n, m = len(V), len(F)
    out = {}

    def tri(name, Vc, Fc, **kw):
        out[name] = off_text(Vc, Fc, **kw)

    Vb, Fb = fibonacci_sphere(700)
    tri("clean.off", twist(blob(Vb)) * 1.3, Fb)
    tri("source_clean.off", V, F)
    # faces collapsed to their centroid (zero area, coincident vertices: welded)
    Vc = V.copy()
    for f in F[rng.choice(m, m // 100, replace=False)]:
        Vc[f] = Vc[f].mean(axis=0)
    tri("collapsed_faces.off", Vc, F)
    # zero-area faces with distinct vertices: one vertex moved onto the opposite edge
    Vz = V.copy()
    for f in F[rng.choice(m, 8, replace=False)]:
        Vz[f[0]] = 0.5 * (Vz[f[1]] + Vz[f[2]])
    tri("zero_area_faces.off", Vz, F)
    # fins: three faces on one edge
    e = F[:5, :2]
    Vf = np.vstack([V, V[e].mean(axis=1) * 1.3])
    tri("nonmanifold_edges.off", Vf, np.vstack([F, np.c_[e, n + np.arange(5)]]))
    # two blobs sharing one vertex (a bow-tie vertex)
    V2 = 0.5 * (V - V[0]) * [1, 1, -1] + V[0]
    F2 = np.where(F == 0, 0, F + n - 1)[:, [0, 2, 1]]
    tri("nonmanifold_vertex.off", np.vstack([V, V2[1:]]), np.vstack([F, F2]))
    # a small floating component
    Vs, Fs = icosphere(1)
    tri("two_components.off", np.vstack([V, 0.1 * Vs + [3, 0, 0]]), np.vstack([F, Fs + n]))
    # holes: the faces around three vertices removed
    holes = np.isin(F, [5, 100, 300]).any(axis=1)
    tri("holes.off", V, F[~holes])
    # quads and polygons (fan-triangulated on reading)
    Vq, Fq = lat_long_blob(cap="triangles")
    out["quads.off"] = off_text(Vq, Fq)
    Vp, Fp = lat_long_blob(cap="polygons")
    out["polygons.off"] = off_text(Vp, Fp)
    # duplicated vertices: every face of a band gets its own copies (a seam, welded back)
    band = np.flatnonzero(np.abs(V[F].mean(axis=1)[:, 2]) < 0.15)
    Fd = F.copy()
    extra = []
    for j in band:
        Fd[j] = n + len(extra) + np.arange(3)
        extra.extend(F[j])
    tri("duplicated_vertices.off", np.vstack([V, V[extra]]), Fd)
    tri("duplicated_faces.off", V, np.vstack([F, F[rng.choice(m, 30, replace=False)][:, [0, 2, 1]]]))
    tri("repeated_index_faces.off", V, np.vstack([F, [[0, 0, 1], [5, 6, 6]]]))
    tri("unreferenced_vertices.off", np.vstack([V, V[:3] * 1.01]), F)
    Ff = F.copy()
    flip = rng.choice(m, m // 10, replace=False)
    Ff[flip] = Ff[flip][:, [0, 2, 1]]
    tri("flipped_faces.off", V, Ff)
    out["colours_comments.off"] = "# exported by a scanner\nCOFF\n\n" + off_text(
        V, F, header="", colours=True
    ).lstrip("\n").replace("\n", "  \n", 3)
    tri("scaled_tiny.off", V * 1e-6 + 1e3, F, digits=17)
    # refused
    Vn = V.copy()
    Vn[10, 1] = np.nan
    tri("nan_vertex.off", Vn, F)
    out["truncated.off"] = "\n".join(off_text(V, F).splitlines()[: n + 100]) + "\n"
    tri("out_of_range.off", V, np.vstack([F, [[0, 1, n + 5]]]))
    tri("all_collapsed.off", np.zeros_like(V), F)
    tri("tetrahedron.off", V[:4] * 0 + np.eye(4, 3), [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    out["binary_garbage.off"] = b"OFF\n\x00\x9f\x12garbage\xff\xfe"
    tri("edge_face.off", V, [list(f) for f in F[:-1]] + [[0, 1]])
    out["negative_count.off"] = "OFF\n-3 1 0\n0 0 0\n"
    out["empty.off"] = ""
    return out


def main():
    for name, text in cases().items():
        with open(os.path.join(HERE, name), "wb") as fh:
            fh.write(text if isinstance(text, bytes) else text.encode())


if __name__ == "__main__":
    main()
