import os

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(ROOT, "examples")
DATA = os.environ.get("SFOP_DATA", os.path.join(ROOT, "..", "shared", "data"))


@pytest.fixture(scope="session")
def example_paths():
    return os.path.join(EXAMPLES, "a.off"), os.path.join(EXAMPLES, "b.off")


@pytest.fixture(scope="session")
def example_gt():
    return np.loadtxt(os.path.join(EXAMPLES, "gt.txt"), dtype=np.int64)


@pytest.fixture(scope="session")
def mesh_a(example_paths):
    import sfop
    return sfop.read_mesh(example_paths[0])


@pytest.fixture(scope="session")
def faust_dir():
    d = os.path.join(DATA, "FAUST_r")
    if not os.path.isdir(d):
        pytest.skip("FAUST_r data not available")
    return d


def load_faust(faust_dir, name):
    """(V, F, 0-based ground-truth indices) of one FAUST_r shape."""
    import sfop
    V, F = sfop.read_mesh(os.path.join(faust_dir, "off", name + ".off"))[:2]
    gt = np.loadtxt(os.path.join(faust_dir, "corres", name + ".vts"), dtype=np.int64) - 1
    return V, F, gt


def write_off(path, V, F, header="OFF"):
    with open(path, "w") as fh:
        fh.write(f"{header}\n{len(V)} {len(F)} 0\n")
        for v in V:
            fh.write(" ".join(repr(float(x)) for x in v) + "\n")
        for f in F:
            fh.write(f"{len(f)} " + " ".join(str(int(i)) for i in f) + "\n")
    return str(path)
