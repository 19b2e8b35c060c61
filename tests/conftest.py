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


@pytest.fixture(scope="session")
def example_error(example_paths, example_gt):
    """The mean geodesic error of a map of the example pair (a -> b) on every ground-truth
    point, through one memoised solver for the whole test run (each point's distances
    solved once); normalised by sqrt(area), so the same on b's unit-area working copy."""
    import sfop
    from sfop.evaluate import Geodesics

    Vb, Fb = sfop.read_mesh(example_paths[1])
    geo = Geodesics(Vb, Fb, memo=True)
    idx = np.arange(len(example_gt))
    return lambda p2p: sfop.geodesic_error(p2p, Vb, Fb, idx, example_gt, geo=geo).mean


@pytest.fixture(scope="session")
def make_hypothesis():
    """A :class:`sfop.ranking.Hypothesis` with given scores, for tests of the ranking rules."""
    from sfop.ranking import Hypothesis
    from sfop.score import MapScore

    def make(p2p, dirichlet, coverage, flipped=False, direction="a->b", descriptor=0.0, turned=False):
        return Hypothesis(
            direction=direction,
            k0=20,
            orientation=1.0,
            flipped=flipped,
            quality=MapScore(dirichlet, coverage),
            stretch=1.0,
            p2p=p2p,
            C=None,
            C0=None,
            start=p2p,
            descriptor=descriptor,
            turned=turned,
        )

    return make


@pytest.fixture
def no_eigensolve(monkeypatch):
    """Make any spectrum computation fail the test."""
    import sfop.shape

    def forbidden(*args, **kwargs):
        raise AssertionError("an eigensolve ran before the input was checked")

    monkeypatch.setattr(sfop.shape, "spectrum", forbidden)
