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


@pytest.fixture(scope="session")
def faust_shape(faust_dir):
    """name -> (V, F, 0-based ground-truth indices) of one FAUST_r shape."""
    import sfop

    def load(name):
        V, F = sfop.read_mesh(os.path.join(faust_dir, "off", name + ".off"))
        return V, F, sfop.read_ground_truth(os.path.join(faust_dir, "corres", name + ".vts"))[:, 0]

    return load
