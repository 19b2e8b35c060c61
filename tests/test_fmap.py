import numpy as np
import pytest

import sfop
from sfop.fmap import _commutator_hessian, descriptor_fmap, orientation_operators
from sfop.pointmap import nearest_neighbors


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_commutator_hessian_matches_energy(sign):
    rng = np.random.default_rng(3)
    Oa, Ob = rng.normal(size=(3, 5, 5)), rng.normal(size=(3, 4, 4))
    C = rng.normal(size=(5, 4))
    H = _commutator_hessian(Ob, Oa, sign)
    direct = sum(np.sum((C @ Ob[f] - sign * Oa[f] @ C) ** 2) for f in range(3))
    assert C.ravel() @ H @ C.ravel() == pytest.approx(direct)


def test_descriptor_laplacian_solve_matches_row_formula():
    rng = np.random.default_rng(4)
    k, d = 8, 12
    la, lb = np.sort(rng.uniform(0, 50, k)), np.sort(rng.uniform(0, 50, k))
    Pa, Pb = rng.normal(size=(k, d)), rng.normal(size=(k, d))
    w = {"descriptor": 1.0, "laplacian": 0.3, "commutativity": 0, "orientation": 0}
    C = descriptor_fmap(la, lb, Pa, Pb, weights=w)
    lap = (lb[None, :] - la[:, None]) ** 2
    mu = 0.3 / lap.mean() * (np.trace(Pb @ Pb.T) / k)   # normalised weight ratio
    for i in range(k):
        row = Pa[i] @ Pb.T @ np.linalg.inv(Pb @ Pb.T + mu * np.diag(lap[i]))
        np.testing.assert_allclose(C[i], row, rtol=1e-6, atol=1e-9)


def test_orientation_operator_flips_under_mirror(mesh_a):
    V, F = mesh_a
    spec = sfop.spectrum(V, F, k=20)
    D = sfop.wks(spec.evals, spec.evecs, spec.mass, 10)
    Q = orientation_operators(spec.vertices, spec.faces, spec.evecs, D)
    Vm = spec.vertices * np.array([-1.0, 1.0, 1.0])
    Qm = orientation_operators(Vm, spec.faces[:, ::-1], spec.evecs, D)
    np.testing.assert_allclose(Qm, -Q, atol=1e-10 * np.abs(Q).max())
    # O_f is antisymmetric in (f, g): Q_f restricted to the basis is antisymmetric
    # when f itself is in the span; check the zero mode instead: O_f(const) = 0
    assert np.abs(Q[:, :, 0]).max() < 1e-8 * np.abs(Q).max()


@pytest.mark.parametrize("dim", [3, 40])
def test_nearest_neighbors_methods_agree(dim):
    rng = np.random.default_rng(dim)
    X, Y = rng.normal(size=(300, dim)), rng.normal(size=(500, dim))
    ref = np.argmin(((X[:, None] - Y[None]) ** 2).sum(-1), axis=1)
    for method in ("auto", "kdtree", "blas"):
        np.testing.assert_array_equal(nearest_neighbors(X, Y, method), ref)
