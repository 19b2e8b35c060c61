import json

import numpy as np
import pytest
from click.testing import CliRunner

from sfop.check import mesh_report
from sfop.io import write_off
from sfop_cli.main import main

TET_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def two_tets(shared_vertex=False):
    V2 = TET_V + [3.0, 0, 0]
    if shared_vertex:  # second tetrahedron moved so its vertex 0 is the first one's vertex 3
        V2 = TET_V - TET_V[0] + TET_V[3]
        V = np.vstack([TET_V, V2[1:]])
        F2 = np.where(TET_F == 0, 3, TET_F + 3)
        return V, np.vstack([TET_F, F2])
    return np.vstack([TET_V, V2]), np.vstack([TET_F, TET_F + 4])


CASES = {
    "closed tetrahedron": (
        TET_V,
        TET_F,
        dict(fit=True, euler_characteristic=2, boundary_loops=0, components=1),
    ),
    "open (one face removed)": (
        TET_V,
        TET_F[1:],
        # its rim (1 + 1 + sqrt 2) over the root of the area left (1/2 + 1/2 + sqrt(3)/2)
        dict(
            fit=True,
            boundary_loops=1,
            boundary_edges=3,
            boundary_ratio=round((2 + 2**0.5) / (1 + 3**0.5 / 2) ** 0.5, 4),
        ),
    ),
    "two components": (*two_tets(), dict(fit=True, components=2, euler_characteristic=4)),
    "bow-tie vertex": (*two_tets(True), dict(fit=True, non_manifold_vertices=1, non_manifold_edges=0)),
    "fin (three faces on an edge)": (
        np.vstack([TET_V, [[0.5, -1, 0.5]]]),
        np.vstack([TET_F, [[0, 1, 4]]]),
        dict(non_manifold_edges=1),
    ),
    "duplicated face": (
        TET_V,
        np.vstack([TET_F, TET_F[:1]]),
        dict(duplicated_faces=1, fit=True, repairs=["1 duplicated faces (kept once)"]),
    ),
    "zero-area face": (
        np.vstack([TET_V, [[0.5, 0, 0]]]),
        np.vstack([TET_F, [[0, 4, 1]]]),
        dict(degenerate_faces=1, fit=True),
    ),
    "unreferenced vertex": (
        np.vstack([TET_V, [[5, 5, 5]]]),
        TET_F,
        dict(
            unreferenced_vertices=1,
            fit=True,
            repairs=["1 unreferenced vertices (mapped like their nearest vertex)"],
        ),
    ),
    "duplicated vertex": (
        np.vstack([TET_V, TET_V[:1]]),
        np.where(TET_F[:1] == 0, 4, TET_F[:1]).tolist() + TET_F[1:].tolist(),
        dict(duplicated_vertices=1, fit=True),
    ),
    "face repeating a vertex": (
        TET_V,
        np.vstack([TET_F, [[0, 0, 1]]]),
        dict(faces_repeating_a_vertex=1, fit=True),
    ),
    "non-finite vertex": (
        np.vstack([TET_V, [[np.nan, 0, 0]]]),
        np.vstack([TET_F, [[0, 1, 4]]]),
        dict(non_finite_vertices=1, fit=False),
    ),
    "zero total area": (
        np.zeros((3, 3)),
        np.array([[0, 1, 2]]),
        dict(fit=False, problems=["zero total area"]),
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_mesh_report(case):
    V, F, expect = CASES[case]
    r = mesh_report(V, F)
    for key, value in expect.items():
        assert r[key] == value, (key, r)


def test_cli_check(tmp_path):
    good = write_off(tmp_path / "t.off", TET_V, TET_F)
    r = CliRunner().invoke(main, ["check", good])
    assert r.exit_code == 0 and r.output.strip().endswith("fit for matching")
    bad = write_off(tmp_path / "r.off", TET_V, np.vstack([TET_F, [[0, 1, 9]]]))
    r = CliRunner().invoke(main, ["check", bad, "--json"])
    assert r.exit_code == 1
    out = json.loads(r.output)
    assert out["fit"] is False and out["problems"] == ["1 faces with out-of-range indices"]


def test_zero_area_face_is_a_warning():
    V, F = np.vstack([TET_V, [[0.5, 0, 0]]]), np.vstack([TET_F, [[0, 4, 1]]])
    r = mesh_report(V, F)
    assert r["problems"] == [] and r["repairs"] == []
    assert r["warnings"][0] == "1 zero-area faces (robust Laplacian)"


def test_a_long_boundary_is_noted_as_a_part():
    r = mesh_report(TET_V, TET_F[1:])
    assert r["warnings"][-1] == (
        f"a boundary of {r['boundary_ratio']:.2f} sqrt(area), above 0.5: a part of a shape (sfop matches "
        "whole shapes and says so when one side is a part)"
    )
    assert not any("part" in w for w in mesh_report(TET_V, TET_F)["warnings"])
