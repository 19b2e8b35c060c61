import numpy as np
import pytest

from sfop.descriptors import wks
from sfop.fmap import commutator_term, descriptor_fmap, orientation_operators
from sfop.pointmap import nearest_neighbors
from sfop.spectrum import spectrum


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_commutator_hessian_matches_energy(sign):
    rng = np.random.default_rng(3)
    Oa, Ob = rng.normal(size=(3, 5, 5)), rng.normal(size=(3, 4, 4))
    C = rng.normal(size=(5, 4))
    H = commutator_term(Ob, Oa, sign).dense()  # row-major vec(C)
    direct = sum(np.sum((C @ Ob[f] - sign * Oa[f] @ C) ** 2) for f in range(3))
    assert C.ravel() @ H @ C.ravel() == pytest.approx(direct)


def test_commutator_applied_from_its_operators_equals_its_matrix():
    # the residuals of the initial map's solve apply the term from its operators,
    # never reading the n x n matrix: the same product (k_a != k_b)
    rng = np.random.default_rng(13)
    Oa, Ob = rng.normal(size=(3, 5, 5)), rng.normal(size=(3, 4, 4))
    X = rng.normal(size=(5, 4))
    term = commutator_term(Ob, Oa, -1.0).scaled(0.7)
    cross = term.cross_matrix(np.float64)
    np.testing.assert_allclose(term.apply_cross(X).ravel(), cross @ X.ravel(), rtol=1e-12)
    H = term.dense()
    Hx = term.coef * term.apply_cross(X) + X @ term.left.T + term.right @ X
    np.testing.assert_allclose(Hx.ravel(), H @ X.ravel(), rtol=1e-12)
    # the stored matrix is the same in single precision; the trace, from the operators
    assert term.cross.dtype == np.float32
    np.testing.assert_allclose(term.cross, cross, rtol=0, atol=1e-6 * np.abs(cross).max())
    assert term.trace() == pytest.approx(np.trace(H), rel=1e-13)


def test_descriptor_laplacian_solve_matches_row_formula():
    rng = np.random.default_rng(4)
    k, d = 8, 12
    la, lb = np.sort(rng.uniform(0, 50, k)), np.sort(rng.uniform(0, 50, k))
    Pa, Pb = rng.normal(size=(k, d)), rng.normal(size=(k, d))
    w = {"descriptor": 1.0, "laplacian": 0.3, "commutativity": 0, "orientation": 0}
    C = descriptor_fmap(la, lb, Pa, Pb, weights=w)
    lap = (lb[None, :] - la[:, None]) ** 2
    mu = 0.3 / lap.mean() * (np.trace(Pb @ Pb.T) / k)  # normalised weight ratio
    for i in range(k):
        row = Pa[i] @ Pb.T @ np.linalg.inv(Pb @ Pb.T + mu * np.diag(lap[i]))
        np.testing.assert_allclose(C[i], row, rtol=1e-6, atol=1e-9)


def test_orientation_operator_flips_under_mirror(mesh_a):
    V, F = mesh_a
    spec = spectrum(V, F, k=20)
    D = wks(spec.evals, spec.evecs, spec.mass, 10)
    Q = orientation_operators(spec.vertices, spec.faces, spec.evecs, D)
    Vm = spec.vertices * np.array([-1.0, 1.0, 1.0])
    Qm = orientation_operators(Vm, spec.faces[:, ::-1], spec.evecs, D)
    np.testing.assert_allclose(Qm, -Q, atol=1e-10 * np.abs(Q).max())
    # O_f is antisymmetric in (f, g): Q_f restricted to the basis is antisymmetric
    # when f itself is in the span; check the zero mode instead: O_f(const) = 0
    assert np.abs(Q[:, :, 0]).max() < 1e-8 * np.abs(Q).max()


def test_orientation_operators_in_blocks_equal_the_definition(mesh_a):
    import scipy.sparse

    from sfop.fmap import face_gradients

    V, F = mesh_a
    rng = np.random.default_rng(2)
    E, D = rng.standard_normal((len(V), 12)), rng.standard_normal((len(V), 5))
    grad_phi, normals, areas = face_gradients(V, F, E)
    grad_d, _, _ = face_gradients(V, F, D)
    # per face and descriptor f: <n x grad f, grad phi_k>, averaged to the face's vertices
    rot = np.cross(normals[:, :, None], grad_d, axis=1)
    Fv = scipy.sparse.coo_matrix(
        (np.repeat(areas / 3, 3), (F.ravel(), np.repeat(np.arange(len(F)), 3))), shape=(len(V), len(F))
    ).tocsr()
    ref = np.stack([E.T @ (Fv @ np.einsum("tc,tck->tk", rot[:, :, f], grad_phi)) for f in range(5)])
    for block in (7, 1000, 10**6):  # a remainder block, several, one
        Q = orientation_operators(V, F, E, D, block=block)
        np.testing.assert_allclose(Q, ref, rtol=1e-10, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("dim", [3, 40])
def test_nearest_neighbors_methods_agree(dim):
    rng = np.random.default_rng(dim)
    X, Y = rng.normal(size=(300, dim)), rng.normal(size=(500, dim))
    ref = np.argmin(((X[:, None] - Y[None]) ** 2).sum(-1), axis=1)
    for method in ("auto", "kdtree", "blas"):
        np.testing.assert_array_equal(nearest_neighbors(X, Y, method), ref)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_point_map_from_kept_queries_is_the_nearest_row(dtype):
    # the blas search with the caller's queries of a larger size (their first k + 1
    # columns) gives the point map of the definition: the nearest row of Phi_b C^T
    from sfop.pointmap import _queries, pointmap_from_fmap

    rng = np.random.default_rng(11)
    Ea, Eb = rng.normal(size=(400, 60)).astype(dtype), rng.normal(size=(350, 60)).astype(dtype)
    C = rng.normal(size=(30, 30))
    Y = Eb[:, :30] @ C.T
    ref = np.argmin(((Ea[:, None, :30] - Y[None]) ** 2).sum(-1), axis=1)
    q = _queries(Ea)
    for got in (
        pointmap_from_fmap(C, Ea, Eb),
        pointmap_from_fmap(C, Ea, Eb, queries=q),
        pointmap_from_fmap(C, Ea, Eb, method="kdtree"),
    ):
        np.testing.assert_array_equal(got, ref)


def test_nested_terms_equal_terms_of_sliced_operators():
    from sfop.fmap import fmap_terms, nested_fmap_terms, solve_fmap

    rng = np.random.default_rng(5)
    K, d = 9, 4
    la, lb = np.sort(rng.uniform(0, 50, K)), np.sort(rng.uniform(0, 50, K))
    Pa, Pb = rng.normal(size=(K, d)), rng.normal(size=(K, d))
    Xa, Xb, Qa, Qb = (rng.normal(size=(d, K, K)) for _ in range(4))
    nested = nested_fmap_terms(la, lb, Pa, Pb, Xa, Xb, Qa, Qb, sizes=[4, 6, 9], orientation_sign=-1.0)
    assert sorted(nested) == [4, 6, 9]
    for k, terms in nested.items():

        def c(O, k=k):
            return O[:, :k, :k]

        direct = fmap_terms(la[:k], lb[:k], Pa[:k], Pb[:k], c(Xa), c(Xb), c(Qa), c(Qb), -1.0)
        for name in direct:
            got, want = terms[name][0], direct[name][0]
            if name in ("commutativity", "orientation"):
                got, want = got.dense(), want.dense()
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(
            solve_fmap(terms, {"orientation": 2.0}), solve_fmap(direct, {"orientation": 2.0}), rtol=1e-10
        )


def test_solve_fmap_minimises_the_dense_energy():
    # the compact descriptor block must act as kron(I, B): compare with a dense solve
    from sfop.fmap import fmap_terms, solve_fmap

    rng = np.random.default_rng(6)
    ka, kb, d = 5, 4, 6
    la, lb = np.sort(rng.uniform(0, 9, ka)), np.sort(rng.uniform(0, 9, kb))
    Pa, Pb = rng.normal(size=(ka, d)), rng.normal(size=(kb, d))
    Xa, Xb = rng.normal(size=(2, ka, ka)), rng.normal(size=(2, kb, kb))
    w = {"descriptor": 1.0, "laplacian": 0.5, "commutativity": 0.7, "orientation": 0}
    terms = fmap_terms(la, lb, Pa, Pb, Xa, Xb)
    B, g = terms["descriptor"]
    Hc = terms["commutativity"][0].dense()
    H = np.kron(np.eye(ka), B) + 0.5 * np.diag(terms["laplacian"][0]) + 0.7 * Hc
    np.testing.assert_allclose(solve_fmap(terms, w), np.linalg.solve(H, g), rtol=1e-7)


@pytest.mark.parametrize("cond", [1e3, 1e6, 1e12])
def test_mixed_precision_solve_matches_double(cond):
    # single-precision Cholesky with refinement, or the double solve where single
    # precision cannot reach it (cond 1e12): the double-precision answer either way
    from sfop.fmap import _spd_solve

    rng = np.random.default_rng(8)
    n = 300
    Q = np.linalg.qr(rng.normal(size=(n, n)))[0]
    H = (Q * np.geomspace(1.0, 1.0 / cond, n)) @ Q.T
    H = 0.5 * (H + H.T)
    rhs = rng.normal(size=n)
    got = _spd_solve(H.copy(), rhs)
    # backward error of a double-precision solve (a single-precision one is ~1e-7)
    assert np.linalg.norm(H @ got - rhs) <= 1e-12 * np.linalg.norm(H, 2) * np.linalg.norm(got)
    with pytest.raises(np.linalg.LinAlgError, match="not positive definite"):
        _spd_solve(-H.copy(), rhs)
    # a single-precision matrix with the exact product and matrix given: the same answer
    # (at cond 1e12 through the double matrix), and refused without them
    single = _spd_solve(H.astype(np.float32), rhs, matvec=H.__matmul__, dense=H.copy)
    assert np.linalg.norm(H @ single - rhs) <= 1e-12 * np.linalg.norm(H, 2) * np.linalg.norm(single)
    with pytest.raises(ValueError, match="needs matvec and dense"):
        _spd_solve(H.astype(np.float32), rhs)


def test_energy_solved_in_double_precision_from_the_operators(monkeypatch):
    # where the single-precision Cholesky fails, the double-precision matrix is built
    # again from the operators (the stored cross terms are single precision): the
    # same functional map, and the minimiser of the energy (zero gradient)
    import scipy.linalg.lapack

    from sfop.fmap import fmap_terms, solve_fmap

    rng = np.random.default_rng(21)
    k, d = 6, 9
    la, lb = np.sort(rng.uniform(0, 30, k)), np.sort(rng.uniform(0, 30, k))
    Pa, Pb = rng.normal(size=(k, d)), rng.normal(size=(k, d))
    Xa, Xb, Qa, Qb = (rng.normal(size=(4, k, k)) for _ in range(4))
    terms = fmap_terms(la, lb, Pa, Pb, Xa, Xb, Qa, Qb)
    w = {"descriptor": 1.0, "laplacian": 0.1, "commutativity": 0.5, "orientation": 2.0}
    single = solve_fmap(terms, w)
    monkeypatch.setattr(scipy.linalg.lapack, "spotrf", lambda a, **kw: (a, 1))
    double = solve_fmap(terms, w)
    np.testing.assert_allclose(single, double, rtol=1e-10, atol=1e-12)
    H = w["descriptor"] * np.kron(np.eye(k), terms["descriptor"][0])
    H += np.diag(w["laplacian"] * terms["laplacian"][0])
    for name in ("commutativity", "orientation"):
        H += w[name] * terms[name][0].dense()
    g = w["descriptor"] * terms["descriptor"][1]
    assert np.linalg.norm(H @ double - g) <= 1e-8 * np.linalg.norm(g)
