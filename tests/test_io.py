import os

import numpy as np
import pytest

import sfop
from sfop.errors import InputError, MeshError
from sfop.io import write_off

TET_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def test_off_roundtrip_keeps_order(tmp_path, mesh_a):
    V, F = mesh_a
    perm = np.random.default_rng(0).permutation(len(V))
    inv = np.argsort(perm)
    p = write_off(tmp_path / "p.off", V[perm], inv[F])
    V2, F2 = sfop.read_mesh(p)
    np.testing.assert_allclose(V2, V[perm])
    np.testing.assert_array_equal(F2, inv[F])


def test_off_comments_colours_header_counts_quads(tmp_path):
    text = (
        "COFF 5 2 0  # header with counts\n# comment line\n\n"
        "0 0 0 255 0 0 255\n1 0 0 0 255 0 255\n1  1   0 0 0 255 255\n0 1 0 1 1 1 1\n"
        "0.5 0.5 1 9 9 9 9\n"
        "4 0 1 2 3 200 10 10\n3 0 1 4\n"
    )
    p = tmp_path / "c.off"
    p.write_text(text)
    V, F = sfop.read_mesh(str(p))
    assert V.shape == (5, 3) and np.allclose(V[2], [1, 1, 0])
    np.testing.assert_array_equal(F, [[0, 1, 2], [0, 2, 3], [0, 1, 4]])


@pytest.mark.parametrize(
    "body, plain",
    [
        ("OFF\n4 4 0\n{v}{f}", True),
        ("COFF\n4 4 0\n{vc}{f}", True),  # vertex colours: extra columns
        ("OFF\n4 4 0\n{v}{fc}", True),  # face colours as integers
        ("OFF\n4 4 0\n{v}{f}trailing words\n", True),  # after the faces: ignored
        ("OFF\n4 4 0\n{v}\n{f}", False),  # a blank line
        ("OFF\n4 4 0\n{v}3 0 2 1 # c\n3 0 1 3\n3 0 3 2\n3 1 2 3\n", False),  # a comment
        ("OFF 4 4 0\n{v}{f}", False),  # counts on the header line
        ("OFF\n4 3 0\n{v}4 0 1 2 3\n3 0 1 3\n3 0 3 2\n", False),  # a quad
        ("OFF\n4 4 0\n0 0\n1 0 0\n0 1 0\n0 0 1\n{f}", False),  # 2 coordinates
        ("OFF\n4 4 0\n{v}3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 x\n", False),  # a bad index
        ("OFF\n5 4 0\n{v}{f}", False),  # more vertices than lines
    ],
)
def test_off_block_reader_agrees_with_line_reader(tmp_path, monkeypatch, body, plain):
    """The block reader takes plain files only, and reads them as the line-by-line reader does."""
    from sfop import io

    v = "".join(f"{x:g} {y:g} {z:g}\n" for x, y, z in TET_V)
    vc = "".join(f"{x:g} {y:g} {z:g} 255 0 0 255\n" for x, y, z in TET_V)
    f = "".join(f"3 {i} {j} {k}\n" for i, j, k in TET_F)
    fc = "".join(f"3 {i} {j} {k} 10 20 30\n" for i, j, k in TET_F)
    p = tmp_path / "m.off"
    p.write_text(body.format(v=v, vc=vc, f=f, fc=fc))
    assert (io._off_blocks(p.read_text()) is not None) == plain

    def read():
        try:
            return sfop.read_mesh(str(p))
        except MeshError as exc:
            return str(exc)

    fast = read()
    monkeypatch.setattr(io, "_off_blocks", lambda text: None)
    slow = read()
    if isinstance(slow, str):
        assert fast == slow
    else:
        np.testing.assert_array_equal(fast[0], slow[0])
        np.testing.assert_array_equal(fast[1], slow[1])
        assert fast[0].dtype == slow[0].dtype and fast[1].dtype == slow[1].dtype


def test_obj_with_texture_and_normal_indices(tmp_path):
    p = tmp_path / "t.obj"
    lines = [
        "# obj",
        "v 0 0 0",
        "v 1 0 0",
        "v 0 1 0",
        "v 0 0 1",
        "vt 0 0",
        "vn 0 0 1",
        "f 1/1/1 3/1/1 2/1/1",
        "f 1//1 2//1 4//1",
        "f -4 -1 -2",
        "f 2 3 4",
    ]
    p.write_text("\n".join(lines) + "\n")
    V, F = sfop.read_mesh(str(p))
    np.testing.assert_allclose(V, TET_V)
    np.testing.assert_array_equal(F, [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


@pytest.mark.parametrize("ext", ["ply", "stl"])
def test_trimesh_formats(tmp_path, ext, mesh_a):
    import trimesh

    V, F = mesh_a
    p = str(tmp_path / f"m.{ext}")
    trimesh.Trimesh(V, F, process=False).export(p)
    V2, F2 = sfop.read_mesh(p)
    assert len(V2) == len(V) and len(F2) == len(F)
    if ext == "ply":  # indexed format: order kept exactly
        np.testing.assert_allclose(V2, V, atol=1e-6)
        np.testing.assert_array_equal(F2, F)
    else:  # STL is a triangle soup: same geometry, vertices numbered by first appearance
        np.testing.assert_allclose(V2[F2], V[F], atol=1e-5)


BAD = {
    "missing": (None, "no such file"),
    "ext": ("x.xyz", "unknown mesh extension"),
    "empty": ("OFF\n0 0 0\n", "empty mesh"),
    "nan": (
        "OFF\n4 4 0\n0 0 0\n1 0 0\n0 nan 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n",
        "non-finite coordinates at 1 vertices (first: vertex 2)",
    ),
    "range": (
        "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 9\n3 0 3 2\n3 1 2 3\n",
        "face 1 has vertex index 9 out of range [0, 3]",
    ),
    "truncated": ("OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n", "file ends after 1 of 4 faces"),
    "badline": ("OFF\n4 4 0\n0 0 0\n1 0 x\n", "line 4: expected 3 vertex coordinates"),
    "count": (
        "OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2\n",
        "line 7: face announces 3 vertices but lists 2",
    ),
    "edge": ("OFF\n4 1 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n2 0 1\n", "face with 2 vertices"),
    "header": ("PLY\n", "expected an OFF header"),
    "binary": (b"OFF\n\x00\x01\x02", "binary data"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_meshes(tmp_path, case):
    content, msg = BAD[case]
    name = content if case == "ext" else "m.off"
    p = tmp_path / name
    if case == "ext":
        p.write_text("x")
    elif content is not None:
        p.write_bytes(content if isinstance(content, bytes) else content.encode())
    with pytest.raises(MeshError) as exc:
        sfop.read_mesh(str(p))
    assert msg in str(exc.value)
    assert str(p) in str(exc.value)
    assert "\n" not in str(exc.value)


def test_write_map_atomic_and_one_based(tmp_path):
    p = tmp_path / "m.txt"
    sfop.write_map(str(p), np.array([2, 0, 1]), one_based=True)
    assert p.read_text() == "3\n1\n2\n"
    np.testing.assert_array_equal(sfop.read_map(str(p), 3, 3, one_based=True), [2, 0, 1])
    assert os.listdir(tmp_path) == ["m.txt"]


def test_write_map_unwritable(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        sfop.write_map(str(tmp_path / "nope" / "m.txt"), np.array([0]))


def test_read_map_checks(tmp_path):
    p = tmp_path / "m.txt"
    p.write_text("0\n5\n")
    with pytest.raises(InputError, match="line 2: index out of range"):
        sfop.read_map(str(p), 2, 3)
    with pytest.raises(InputError, match="map has 2 lines but the source mesh has 3"):
        sfop.read_map(str(p), 3, 9)
