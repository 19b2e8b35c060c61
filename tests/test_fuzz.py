"""Property and fuzz tests: malformed input ends in a clear one-line error or a valid
result, never a traceback or a hang. Bounded example counts keep this under a minute."""

import contextlib
import json
import os
import tempfile

import numpy as np
import pytest
from click.testing import CliRunner

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

import sfop  # noqa: E402
from sfop.errors import InputError  # noqa: E402
from sfop_cli.main import main  # noqa: E402

SETTINGS = settings(
    max_examples=300,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

TET_V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
TET_F = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
OFF = ("OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 2 1\n3 0 1 3\n3 0 3 2\n3 1 2 3\n").encode()
OBJ = (
    "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nvt 0 0\nvn 0 0 1\n"
    "f 1/1/1 3/1/1 2/1/1\nf 1 2 4\nf 1//1 4//1 3//1\nf 2 3 4\n"
).encode()


def _ply_stl(ext, binary):
    import trimesh

    m = trimesh.Trimesh(TET_V, TET_F, process=False)
    return (
        m.export(file_type=ext, encoding="binary" if binary else "ascii")
        if ext == "ply"
        else m.export(file_type="stl" if binary else "stl_ascii")
    )


SEEDS = {".off": [OFF], ".obj": [OBJ]}
try:
    SEEDS[".ply"] = [_ply_stl("ply", True), _ply_stl("ply", False)]
    SEEDS[".stl"] = [_ply_stl("stl", True), _ply_stl("stl", False)]
except Exception:  # pragma: no cover - trimesh missing or unable to export
    pass
for _ext in SEEDS:
    SEEDS[_ext] = [s if isinstance(s, bytes) else s.encode() for s in SEEDS[_ext]]

TOKENS = [
    b"nan",
    b"inf",
    b"-inf",
    b"-1",
    b"0",
    b"1e308",
    b"99999999999999999999",
    b"4294967296",
    b"x",
    b"",
    b" ",
    b"\n",
    b"\t",
    b"#",
    b"3",
    b"-0",
    b"1.5",
    b"\x00",
    b"\xff\xfe",
    b"element",
    b"vertex",
    b"face",
    b"end_header",
    b"f",
    b"v",
    b"OFF",
    b"COFF",
    b"/",
    b"//",
]


@st.composite
def mutated(draw, seeds):
    """A valid file of some format, then a few random edits: token swaps, cuts, inserts."""
    data = bytearray(draw(st.sampled_from(seeds)))
    for _ in range(draw(st.integers(1, 4))):
        op = draw(st.sampled_from(["token", "truncate", "insert", "flip", "dup_line", "garbage"]))
        pos = draw(st.integers(0, max(len(data) - 1, 0)))
        if op == "token":
            end = pos
            while end < len(data) and data[end : end + 1] not in (b" ", b"\n"):
                end += 1
            data[pos:end] = draw(st.sampled_from(TOKENS))
        elif op == "truncate":
            del data[pos:]
        elif op == "insert":
            data[pos:pos] = draw(st.sampled_from(TOKENS)) + b" "
        elif op == "flip" and data:
            data[pos] = draw(st.integers(0, 255))
        elif op == "dup_line":
            lines = bytes(data).split(b"\n")
            i = draw(st.integers(0, len(lines) - 1))
            lines.insert(i, lines[i])
            data = bytearray(b"\n".join(lines))
        else:
            data = bytearray(draw(st.binary(max_size=200)))
    return bytes(data)


@contextlib.contextmanager
def written(data, name):
    """Path of a temporary file holding ``data`` (bytes), removed afterwards."""
    with tempfile.TemporaryDirectory() as d:
        path = os.path.join(d, name)
        with open(path, "wb") as fh:
            fh.write(data)
        yield path


def _one_line_error(exc):
    msg = str(exc)
    assert msg and "\n" not in msg, repr(msg)
    assert len(msg) < 400, msg


def _check_read(path):
    try:
        V, F = sfop.read_mesh(path)
    except InputError as exc:
        _one_line_error(exc)
        assert os.path.basename(path) in str(exc)
        return None
    assert V.ndim == 2 and V.shape[1] == 3 and np.isfinite(V).all()
    assert F.ndim == 2 and F.shape[1] == 3 and len(F) > 0
    assert F.min() >= 0 and F.max() < len(V)
    return V, F


@pytest.mark.parametrize("ext", sorted(SEEDS))
def test_fuzz_mesh_readers(ext):
    @SETTINGS
    @given(mutated(SEEDS[ext]))
    def run(data):
        with written(data, "m" + ext) as path:
            _check_read(path)

    run()


@SETTINGS
@given(st.binary(max_size=300), st.sampled_from([".off", ".obj", ".ply", ".stl"]))
def test_fuzz_random_bytes(data, ext):
    with written(data, "m" + ext) as path:
        _check_read(path)


@SETTINGS
@given(mutated([OFF]))
def test_fuzz_check_command(data):
    """`sfop check` on malformed files: exit 0 or 1, a report or one error line."""
    with written(data, "m.off") as path:
        r = CliRunner().invoke(main, ["check", path, "--json"])
        assert r.exception is None or isinstance(r.exception, SystemExit), r.output
        assert r.exit_code in (0, 1)
        if r.output.startswith("sfop: error: "):
            assert len(r.output.strip().splitlines()) == 1
        else:
            rep = json.loads(r.output)
            assert rep["fit"] == (r.exit_code == 0)


@SETTINGS
@given(mutated([OFF]))
def test_fuzz_repair(data):
    """Whatever the reader accepts, repair gives a clean working mesh and a complete map back."""
    from sfop.repair import repair_mesh

    with written(data, "m.off") as path:
        got = _check_read(path)
    if got is None:
        return
    V, F = got
    try:
        Vw, Fw, rep = repair_mesh(V, F)
    except InputError as exc:
        _one_line_error(exc)
        return
    assert rep.nearest.shape == (len(V),) and 0 <= rep.nearest.min() and rep.nearest.max() < len(Vw)
    assert len(rep.original) == len(Vw) and np.array_equal(V[rep.original], Vw)
    used = np.zeros(len(Vw), bool)
    used[Fw.ravel()] = True
    assert used.all()
    assert not ((Fw[:, 0] == Fw[:, 1]) | (Fw[:, 1] == Fw[:, 2]) | (Fw[:, 0] == Fw[:, 2])).any()


# ----------------------------------------------------------------------------- filter banks
JSON_LEAF = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**12), 10**12),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
)
JSON_ANY = st.recursive(
    JSON_LEAF,
    lambda c: st.one_of(st.lists(c, max_size=4), st.dictionaries(st.text(max_size=8), c, max_size=4)),
    max_leaves=12,
)


def _presets():
    out = []
    for name in sfop.preset_names():
        from importlib import resources

        out.append(json.loads(resources.files("sfop").joinpath("presets", name + ".json").read_text()))
    out.append(
        {
            "stages": [
                {
                    "family": "jacobi",
                    "order": 3,
                    "filters": 2,
                    "sizes": [10, 20],
                    "coefficients": [[1, 0, 0, 0], [0, 1, 0, 0]],
                }
            ]
        }
    )
    out.append({"stages": [{"family": "heat", "times": [0.1, 1.0], "relative": True, "sizes": 30}]})
    return out


@st.composite
def mutated_schedule(draw):
    """A valid schedule with one value somewhere replaced by arbitrary JSON (or a key dropped)."""
    d = json.loads(json.dumps(draw(st.sampled_from(_presets()))))
    node = d
    for _ in range(draw(st.integers(0, 4))):
        keys = (
            list(node) if isinstance(node, dict) else list(range(len(node))) if isinstance(node, list) else []
        )
        if not keys:
            break
        key = draw(st.sampled_from(keys))
        if not isinstance(node[key], (dict, list)) or draw(st.booleans()):
            if isinstance(node, dict) and draw(st.integers(0, 5)) == 0:
                del node[key]
            else:
                node[key] = draw(JSON_ANY)
            break
        node = node[key]
    return d


def _check_schedule(obj):
    from sfop.refine import stage_mask

    try:
        sched = sfop.get_schedule(obj)
        evals = np.r_[0.0, np.cumsum(np.linspace(1.0, 3.0, max(sched.k_max, 2) - 1))]
        for i, stage in enumerate(sched.stages):
            # every mask up to size 400, and the largest: (size, size) masks at thousands of
            # sizes up to the 10,000 limit would take hours and test nothing new
            for size in sorted({s for s in stage.sizes if s <= 400} | {max(stage.sizes)}):
                W = stage_mask(stage, evals, evals * 1.1, size, where=f"stages[{i}]")
                assert W.shape == (size, size) and np.isfinite(W).all()
    except InputError as exc:
        _one_line_error(exc)


@SETTINGS
@given(mutated_schedule())
def test_fuzz_filter_bank_dicts(d):
    _check_schedule(d)


@SETTINGS
@given(st.one_of(JSON_ANY, st.binary(max_size=100)))
def test_fuzz_filter_bank_files(obj):
    with written(obj if isinstance(obj, bytes) else json.dumps(obj).encode(), "bank.json") as path:
        _check_schedule(path)


# ----------------------------------------------------------------------------- maps and lists
@SETTINGS
@given(mutated([b"0\n1\n2\n3\n"]))
def test_fuzz_read_map(data):
    with written(data, "map.txt") as path:
        try:
            p2p = sfop.read_map(path, 4, 4)
        except InputError as exc:
            _one_line_error(exc)
            return
        assert p2p.shape == (4,) and p2p.min() >= 0 and p2p.max() < 4


@SETTINGS
@given(mutated([b"a.off b.off\nc.off,d.off,name\n"]))
def test_fuzz_pair_list(data):
    from sfop.batch import read_pairs

    with written(data, "pairs.txt") as path:
        try:
            pairs = read_pairs(path)
        except InputError as exc:
            _one_line_error(exc)
            return
        assert pairs and all(p.source and p.target and p.name for p in pairs)


# ----------------------------------------------------------------------------- whole pipeline
def _icosphere1():
    """A small closed surface with no symmetry: a bumped ellipsoid."""
    from sfop.geometry import icosphere

    V, F = icosphere(1)
    return V * [1.0, 0.8, 1.3] + 0.3 * V[:, [0]] ** 2 + 0.2 * V[:, [1]] * V[:, [2]], F


ICO_V, ICO_F = _icosphere1()
FAST = {
    "init": {"candidates": [], "k": 6},
    "stages": [{"family": "zoomout", "sizes": {"start": 4, "stop": 10, "step": 3}}],
}


@st.composite
def damaged_mesh(draw):
    """A small closed mesh with random structural and numeric damage."""
    V, F = ICO_V.copy(), ICO_F.copy()
    _n, _m = len(V), len(F)
    for _ in range(draw(st.integers(0, 4))):
        op = draw(
            st.sampled_from(
                [
                    "dup_vertex",
                    "collapse",
                    "repeat_index",
                    "dup_face",
                    "drop_faces",
                    "unreferenced",
                    "scale",
                    "flatten",
                    "point",
                ]
            )
        )
        if op == "dup_vertex":
            i = draw(st.integers(0, len(V) - 1))
            V = np.vstack([V, V[i]])
            F = np.where(F == i, len(V) - 1, F) if draw(st.booleans()) else F
        elif op == "collapse":
            f = F[draw(st.integers(0, len(F) - 1))]
            V[f] = V[f].mean(axis=0)
        elif op == "repeat_index":
            j = draw(st.integers(0, len(F) - 1))
            F = F.copy()
            F[j, 1] = F[j, 0]
        elif op == "dup_face":
            F = np.vstack([F, F[draw(st.integers(0, len(F) - 1))]])
        elif op == "drop_faces":
            keep = draw(st.lists(st.booleans(), min_size=len(F), max_size=len(F)))
            if any(keep):
                F = F[np.array(keep)]
        elif op == "unreferenced":
            V = np.vstack([V, draw(st.sampled_from([[9.0, 9, 9], [0.0, 0, 0]]))])
        elif op == "scale":
            V = V * draw(st.sampled_from([1e-150, 1e-9, 1e9, 1e150, -1.0]))
        elif op == "flatten":
            V[:, 2] = 0.0
        else:
            V[:] = V[0]
    return V, F


@pytest.mark.slow
@settings(max_examples=100, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow])
@given(damaged_mesh())
def test_fuzz_match_damaged_meshes(mesh):
    """The whole CLI on damaged meshes: a map with one in-range index per input vertex,
    or one error line; never a traceback."""
    V, F = mesh
    with tempfile.TemporaryDirectory() as d:
        src = os.path.join(d, "a.off")
        with open(src, "w") as fh:
            fh.write(f"OFF\n{len(V)} {len(F)} 0\n")
            np.savetxt(fh, V, fmt="%.17g")
            np.savetxt(fh, np.c_[np.full(len(F), 3), F], fmt="%d")
        tgt = os.path.join(d, "b.off")
        with open(tgt, "w") as fh:
            fh.write(f"OFF\n{len(ICO_V)} {len(ICO_F)} 0\n")
            np.savetxt(fh, ICO_V, fmt="%.17g")
            np.savetxt(fh, np.c_[np.full(len(ICO_F), 3), ICO_F], fmt="%d")
        bank = os.path.join(d, "fast.json")
        with open(bank, "w") as fh:
            json.dump(FAST, fh)
        out = os.path.join(d, "map.txt")
        r = CliRunner().invoke(main, ["match", src, tgt, "-o", out, "-f", bank, "-k", "12", "-q"])
        assert r.exception is None or isinstance(r.exception, SystemExit), (r.output, r.exception)
        hypothesis.event("map" if r.exit_code == 0 else r.output.split(":")[-1].strip()[:40])
        if r.exit_code == 0:
            p2p = np.loadtxt(out, dtype=np.int64, ndmin=1)
            assert p2p.shape == (len(V),) and p2p.min() >= 0 and p2p.max() < len(ICO_V)
        else:
            assert r.exit_code == 1
            lines = r.output.strip().splitlines()
            assert len(lines) == 1 and lines[0].startswith("sfop: error: "), r.output
            assert not os.path.exists(out)
