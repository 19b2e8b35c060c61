import numpy as np
import pytest

import sfop
from sfop.errors import MeshError
from sfop.repair import repair_mesh

TET_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def test_clean_mesh_is_untouched():
    V, F, rep = repair_mesh(TET_V, TET_F)
    assert V is not None and not rep.changed
    np.testing.assert_array_equal(F, TET_F)
    np.testing.assert_array_equal(rep.nearest, np.arange(4))


def test_weld_duplicates_and_unreferenced():
    # vertex 4 is a copy of vertex 1 used by one face; vertex 5 is unused, near vertex 3
    V = np.vstack([TET_V, TET_V[1], [0, 0, 1.1]])
    F = np.array([[0, 2, 1], [0, 4, 3], [0, 3, 2], [1, 2, 3], [1, 2, 3], [0, 0, 2]])
    Vw, Fw, rep = repair_mesh(V, F)
    np.testing.assert_array_equal(Vw, TET_V)
    np.testing.assert_array_equal(Fw, TET_F)
    np.testing.assert_array_equal(rep.nearest, [0, 1, 2, 3, 1, 3])
    np.testing.assert_array_equal(rep.original, [0, 1, 2, 3])
    assert rep.notes == [
        "welded 1 duplicated vertices",
        "dropped 1 faces that repeat a vertex",
        "dropped 1 duplicated faces",
        "1 unreferenced vertices take the map of their nearest neighbour",
    ]
    # a map between working meshes, pulled back to input vertices
    target = repair_mesh(V, F)[2]
    np.testing.assert_array_equal(rep.pull_map(np.array([3, 2, 1, 0]), target), [3, 2, 1, 0, 2, 0])


def test_nothing_left():
    with pytest.raises(MeshError, match="no valid triangle left"):
        repair_mesh(TET_V, np.array([[0, 0, 1], [2, 2, 2]]))


def test_repaired_mesh_gets_the_clean_map(example_paths):
    """A source with defects that repair removes exactly is matched as the clean mesh,
    and its extra vertices take the map of the vertex they copy."""
    (V, F), (Vb, Fb) = sfop.read_mesh(example_paths[0]), sfop.read_mesh(example_paths[1])
    clean = sfop.match((V, F), (Vb, Fb), filters="zoomout").p2p
    n = len(V)
    Fd = F.copy()
    Fd[:40] = np.where(Fd[:40] == F[0, 0], n, Fd[:40])  # a seam: copy n of F[0, 0]
    Vd = np.vstack([V, V[F[0, 0]], V[7] + 1e-4])  # n+1: unreferenced, at vertex 7
    Fd = np.vstack([Fd, F[100:130][:, ::-1], [[3, 3, 4]]])  # duplicated and repeat faces
    nb = len(Vb)
    Vbd = np.vstack([Vb, Vb[:2]])  # unreferenced copies in the target
    res = sfop.match((Vd, Fd), (Vbd, Fb), filters="zoomout")
    assert res.p2p.shape == (n + 2,)
    np.testing.assert_array_equal(res.p2p[:n], clean)
    assert res.p2p[n] == clean[F[0, 0]] and res.p2p[n + 1] == clean[7]
    assert res.p2p.max() < nb


def test_touching_surfaces_are_not_welded():
    # two closed tetrahedra whose vertices 3 and 4 coincide: distinct points of the
    # surface that touch, not a seam; welding them would pinch the surface
    V2 = TET_V - TET_V[0] + TET_V[3]
    V = np.vstack([TET_V, V2])
    F = np.vstack([TET_F, TET_F + 4])
    Vw, Fw, rep = repair_mesh(V, F)
    assert not rep.changed and len(Vw) == 8
    from sfop.check import mesh_report

    r = mesh_report(V, F)
    assert r["duplicated_vertices"] == 1 and r["welded_vertices"] == 0 and r["repairs"] == []
    assert "1 coincident interior vertices (touching surfaces, kept apart)" in r["warnings"]


def test_small_components_are_left_out_and_mapped_through_their_nearest_vertex():
    """A body with two crumbs (as marching cubes leaves them): matched on the body alone,
    the crumbs' vertices take the map of their nearest body vertex, and no vertex of a
    is sent onto b's crumbs."""
    import sfop
    from sfop.geometry import icosphere
    from sfop.spectrum import spectrum

    V, F = icosphere(3)
    V = V * [1.0, 0.8, 1.3] + 0.2 * V[:, [0]] ** 2
    crumbs = [0.03 * V + [1.2, 0, 0], 0.02 * V + [0, 0, -1.5]]
    Va = np.vstack([V, *crumbs])
    Fa = np.vstack([F, F + len(V), F + 2 * len(V)])
    Vw, Fw, rep = repair_mesh(Va, Fa, "a")
    assert len(Vw) == len(V) and rep.notes[0].startswith("matched on 1 of 3 connected components")
    assert np.array_equal(rep.original, np.arange(len(V)))
    # one zero eigenvalue: the crumbs no longer carry constant eigenfunctions of their own
    ev = spectrum(Vw, Fw, k=5).evals
    assert ev[0] < 1e-8 < ev[1]
    perm = np.random.default_rng(2).permutation(len(Va))
    inv = np.argsort(perm)
    res = sfop.match((Va, Fa), (Va[perm], inv[Fa]), "meyer", k=60)
    body = inv[: len(V)]
    assert np.isin(res.p2p, body).all()  # never onto b's crumbs
    assert (res.p2p[: len(V)] == body).mean() > 0.95
    lost = np.arange(len(V), len(Va))
    np.testing.assert_array_equal(res.p2p[lost], res.p2p[rep.nearest[lost]])
