import numpy as np
import pytest

import sfop
from sfop.errors import InputError


@pytest.fixture(scope="module")
def spec(mesh_a):
    return sfop.spectrum(*mesh_a, k=60)


def test_mass_orthonormal_and_sorted(spec):
    G = spec.evecs.T @ (spec.mass[:, None] * spec.evecs)
    np.testing.assert_allclose(G, np.eye(spec.k), atol=1e-8)
    assert np.all(np.diff(spec.evals) >= -1e-9)
    assert abs(spec.evals[0]) < 1e-6 * spec.evals[-1]
    assert spec.mass.sum() == pytest.approx(1.0)


def test_generalized_eigen_equation(spec):
    W, A = sfop.laplacian(spec.vertices, spec.faces)
    R = W @ spec.evecs - (A[:, None] * spec.evecs) * spec.evals[None, :]
    assert np.abs(R).max() < 1e-6 * spec.evals[-1] * A.max()


def test_scale_and_translation_invariance(mesh_a, spec):
    V, F = mesh_a
    s2 = sfop.spectrum(V * 1e3 + 5.0, F, k=60)
    np.testing.assert_allclose(s2.evals, spec.evals, rtol=1e-6, atol=1e-8)


def test_k_too_large(mesh_a):
    V, F = mesh_a
    with pytest.raises(InputError, match="mesh too small for k=3000: it has 2562 vertices"):
        sfop.spectrum(V, F, k=3000, name="a.off")


def test_wks_shape_and_norm(spec):
    D = sfop.wks(spec.evals, spec.evecs, spec.mass, n_energies=50)
    assert D.shape == (spec.n_vertices, 50)
    np.testing.assert_allclose(spec.mass @ D ** 2, 1.0)
    assert (D >= 0).all()
