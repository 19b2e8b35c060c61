"""The bad-mesh corpus through the CLI: a valid map or a one-line error, never a traceback."""

import json
import os

import numpy as np
import pytest
from click.testing import CliRunner

from sfop_cli.main import main

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "bad_meshes")
EXPECTED = json.load(open(os.path.join(HERE, "expected.json")))


def test_corpus_is_complete():
    files = {f for f in os.listdir(HERE) if f.endswith(".off")} - {"clean.off"}
    assert files == set(EXPECTED)


def _vertex_count(path):
    with open(path) as fh:
        lines = [ln.split("#")[0].strip() for ln in fh]
    counts = [ln for ln in lines if ln and ln[0].isdigit()][0]
    return int(counts.split()[0])


@pytest.mark.parametrize("case", sorted(EXPECTED))
def test_bad_mesh_outcome(tmp_path, case):
    expect = EXPECTED[case]
    src, tgt = os.path.join(HERE, case), os.path.join(HERE, "clean.off")
    out = tmp_path / "map.txt"
    r = CliRunner().invoke(main, ["match", src, tgt, "-o", str(out)])
    assert r.exception is None or isinstance(r.exception, SystemExit), r.output
    assert "Traceback" not in r.output
    if expect["outcome"] == "map":
        assert r.exit_code == 0, r.output
        p2p = np.loadtxt(out, dtype=np.int64)
        assert p2p.shape == (_vertex_count(src),)
        assert p2p.min() >= 0 and p2p.max() < _vertex_count(tgt)
        # every message on stderr is a one-line note, none an error
        assert all(ln.startswith("sfop: ") and "error" not in ln for ln in r.output.splitlines()), r.output
    else:
        assert r.exit_code == 1
        lines = r.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("sfop: error: "), r.output
        assert expect["message"] in lines[0] and case in lines[0]
        assert not out.exists()
        assert os.listdir(tmp_path) == []
