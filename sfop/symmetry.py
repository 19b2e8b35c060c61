"""Step 5: partial symmetric flips, found and undone.

A map between two near-symmetric shapes (people, animals) can be right on one
part and mirrored on another: the legs matched correctly, the upper body
left/right swapped. Refinement cannot undo it (both parts are locally
isometric) and the global orientation term of the initial map does not see it.
Locally it shows plainly: a mirrored part maps each triangle of a onto b with
its winding reversed.

:func:`orientation_field` measures that per vertex; :func:`flip_region` gives
the mirrored part; composing the map there with an intrinsic self-symmetry of
one of the two shapes (``pipeline.symmetry_map``) gives the unflipped
candidate, which ``pipeline.correct_flips`` refines and keeps only if its own
field says it is less mirrored.
"""
import numpy as np

from .repair import edge_table

FIELD_K = 30   # eigenfunctions of a for the low-pass of the orientation field


def vertex_normals(V, F):
    """Area-weighted unit vertex normals (n, 3) of a triangle mesh."""
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    N = np.zeros_like(V, dtype=np.float64)
    for j in range(3):
        np.add.at(N, F[:, j], n)
    norm = np.linalg.norm(N, axis=1, keepdims=True)
    return N / np.where(norm > 0, norm, 1.0)


def face_orientation(Va, Fa, Vb, Fb, p2p):
    """Per face of a (m_a,): +1 where the map keeps its winding on b, -1 where it
    reverses it, 0 where the image triangle is degenerate (two corners on one vertex).

    The image triangle ``(Vb[p2p[i]], Vb[p2p[j]], Vb[p2p[k]])`` is compared with
    b's vertex normals at its corners.
    """
    W = Vb[p2p[Fa]]                                   # (m_a, 3, 3)
    n = np.cross(W[:, 1] - W[:, 0], W[:, 2] - W[:, 0])
    ref = vertex_normals(Vb, Fb)[p2p[Fa]].sum(axis=1)
    return np.sign(np.einsum("ij,ij->i", n, ref))


def orientation_field(spec_a, spec_b, p2p, k=FIELD_K):
    """Smooth per-vertex orientation of a point map a -> b, (n_a,) in about [-1, 1].

    The face signs of :func:`face_orientation` averaged onto the vertices and
    low-passed on the first ``k`` eigenfunctions of a: positive where the map
    preserves orientation, negative on a mirrored part.
    """
    Fa = spec_a.faces
    s = face_orientation(spec_a.vertices, Fa, spec_b.vertices, spec_b.faces,
                         np.asarray(p2p, dtype=np.int64))
    total = np.zeros(spec_a.n_vertices)
    count = np.zeros(spec_a.n_vertices)
    for j in range(3):
        np.add.at(total, Fa[:, j], s)
        np.add.at(count, Fa[:, j], np.abs(s))
    v = total / np.maximum(count, 1.0)
    E = spec_a.evecs[:, :min(k, spec_a.k)]
    return E @ (E.T @ (spec_a.mass * v))


def flip_region(field, mass):
    """(mask (n_a,) bool, area share) of the part where the field is negative."""
    R = field < 0
    return R, float(mass[R].sum() / mass.sum())


def map_stretch(spec_a, spec_b, p2p):
    """Mean length on b of the images of a's edges, over a's mean edge length.

    About 1 for a near-isometric map that is as smooth as the two triangulations
    allow (both shapes have unit area); a seam (a part of a sent to the far side
    of b, as a partial flip or a swapped limb does) raises it.
    """
    E = edge_table(spec_a.faces)[0]
    Va, Vb = spec_a.vertices, spec_b.vertices
    p2p = np.asarray(p2p, dtype=np.int64)
    image = np.linalg.norm(Vb[p2p[E[:, 0]]] - Vb[p2p[E[:, 1]]], axis=1).mean()
    edge = np.linalg.norm(Va[E[:, 0]] - Va[E[:, 1]], axis=1).mean()
    return float(image / edge)
