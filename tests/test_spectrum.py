import numpy as np
import pytest

from sfop.descriptors import wks
from sfop.errors import InputError
from sfop.spectrum import laplacian, spectrum


@pytest.fixture(scope="module")
def spec(mesh_a):
    return spectrum(*mesh_a, k=60)


def test_mass_orthonormal_and_sorted(spec):
    G = spec.evecs.T @ (spec.mass[:, None] * spec.evecs)
    np.testing.assert_allclose(G, np.eye(spec.k), atol=1e-8)
    assert np.all(np.diff(spec.evals) >= -1e-9)
    assert abs(spec.evals[0]) < 1e-6 * spec.evals[-1]
    assert spec.mass.sum() == pytest.approx(1.0)


def test_generalized_eigen_equation(spec):
    W, A = laplacian(spec.vertices, spec.faces)
    R = W @ spec.evecs - (A[:, None] * spec.evecs) * spec.evals[None, :]
    assert np.abs(R).max() < 1e-6 * spec.evals[-1] * A.max()


def test_scale_and_translation_invariance(mesh_a, spec):
    V, F = mesh_a
    s2 = spectrum(V * 1e3 + 5.0, F, k=60)
    np.testing.assert_allclose(s2.evals, spec.evals, rtol=1e-6, atol=1e-8)


def test_k_too_large(mesh_a):
    V, F = mesh_a
    with pytest.raises(InputError, match="mesh too small for k=3000: it has 2562 vertices"):
        spectrum(V, F, k=3000, name="a.off")


def test_wks_shape_and_norm(spec):
    D = wks(spec.evals, spec.evecs, spec.mass, n_energies=50)
    assert D.shape == (spec.n_vertices, 50)
    np.testing.assert_allclose(spec.mass @ D**2, 1.0)
    assert (D >= 0).all()


def test_collapsed_faces_switch_to_robust_laplacian(mesh_a, caplog, monkeypatch):
    import logging

    monkeypatch.setattr(logging.getLogger("sfop"), "propagate", True)
    caplog.set_level(logging.WARNING, logger="sfop")  # a CLI test may have left it at ERROR
    V, F = mesh_a
    ref = spectrum(V, F, k=20)
    V2 = V.copy()
    for f in np.random.default_rng(0).choice(len(F), 10, replace=False):
        V2[F[f, 1]] = V2[F[f, 0]]  # collapse the face to zero area, indices unchanged
    from sfop.spectrum import unit_area

    W, A = laplacian(unit_area(V2, F)[0], F)
    assert not (np.isfinite(W.data).all() and (A > 0).all())
    s = spectrum(V2, F, k=20, name="c.off")
    assert "c.off: cotangent Laplacian is not valid" in caplog.text
    assert s.n_vertices == len(V) and np.isfinite(s.evecs).all()
    np.testing.assert_allclose(s.evals[1:], ref.evals[1:], rtol=0.05)


def test_robust_equals_cotan_on_a_clean_mesh(mesh_a):
    V, F = mesh_a
    a = spectrum(V, F, k=15, laplacian_kind="cotan").evals
    b = spectrum(V, F, k=15, laplacian_kind="robust").evals
    np.testing.assert_allclose(b[1:], a[1:], rtol=1e-2)


def test_spectrum_is_the_same_on_every_run():
    # an ellipsoid has near-repeated eigenvalues: with ARPACK's random start vector the
    # basis of such an eigenspace (and so a map) changed from run to run
    from sfop.geometry import icosphere

    V, F = icosphere(3)
    V = V * np.array([1.0, 0.8, 1.3])
    s1, s2 = spectrum(V, F, k=30), spectrum(V, F, k=30)
    np.testing.assert_array_equal(s1.evecs, s2.evecs)


def test_intrinsic_delaunay_operator():
    """On a Delaunay mesh it is the cotangent stiffness; on a stretched mesh, whose
    cotangent weights go negative, it has none, and it stays a Laplacian (PSD, rows sum to 0)."""
    from sfop.geometry import icosphere, unit_area

    V, F = icosphere(3)
    Wc, _ = laplacian(unit_area(V, F)[0], F, "cotan")
    Wd, Ad = laplacian(unit_area(V, F)[0], F, "delaunay")
    assert abs(Wc - Wd).max() < 1e-12 and Ad.sum() == pytest.approx(1.0)
    Vs = unit_area(V * [1.0, 1.0, 6.0], F)[0]
    for kind, n_negative in (("cotan", lambda n: n > 500), ("delaunay", lambda n: n == 0)):
        W, A = laplacian(Vs, F, kind)
        C = W.tocoo()
        off = C.row != C.col
        assert n_negative(int((C.data[off] > 1e-12).sum())), (
            kind
        )  # W = -cot: a positive entry is a negative weight
        np.testing.assert_allclose(W @ np.ones(len(V)), 0, atol=1e-9)
        assert (A > 0).all()
    assert spectrum(Vs, F, k=6, laplacian_kind="delaunay").evals[1] > 0


def test_spectrum_in_slices_equals_one_lanczos_run(mesh_a, spec, monkeypatch):
    # slices of 10 (+ 4 overlapping) eigenpairs give the same spectrum as one run: the
    # same eigenvalues, A-orthonormal eigenvectors spanning the same eigenspaces
    from sfop import spectrum as S

    monkeypatch.setattr(S, "SLICE_VERTICES", 0)
    monkeypatch.setattr(S, "SLICE_PAIRS", 10)
    monkeypatch.setattr(S, "SLICE_OVERLAP", 4)
    runs, arpack = [], []
    real, real_arpack = S._slice, S._lanczos
    works = []
    monkeypatch.setattr(S, "_slice", lambda *a: runs.append(a[3]) or works.append(a[7]) or real(*a))
    monkeypatch.setattr(S, "_lanczos", lambda *a: arpack.append(a[2]) or real_arpack(*a))
    sliced = spectrum(*mesh_a, k=60)
    assert len(runs) >= 6 and runs[0] == 14  # sliced, not one run of 60
    assert all(w is works[0] for w in works)  # one basis array for every slice
    assert arpack == []  # every slice by block Lanczos
    np.testing.assert_allclose(sliced.evals[1:], spec.evals[1:], rtol=1e-9)
    G = sliced.evecs.T @ (sliced.mass[:, None] * sliced.evecs)
    np.testing.assert_allclose(G, np.eye(60), atol=1e-8)
    # each eigenvector of one run lies in the span of the slices' (distinct eigenvalues)
    P = spec.evecs.T @ (spec.mass[:, None] * sliced.evecs)
    np.testing.assert_allclose(np.linalg.norm(P, axis=1), 1.0, atol=1e-6)


def test_block_lanczos_equals_arpack_and_gives_up_at_its_basis_limit(mesh_a, spec, monkeypatch):
    import scipy.sparse as sp

    from sfop import spectrum as S

    W, A = S.laplacian(spec.vertices, spec.faces)
    v0 = np.random.default_rng(0).standard_normal(len(A))
    for sigma in (-0.01, 400.0):  # the bottom (the constant) and a middle slice
        e, X = S._block_lanczos(W, A, 20, sigma, np.random.default_rng(1))
        e2, X2 = S._lanczos(W, sp.diags(A).tocsc(), 20, sigma, v0)
        np.testing.assert_allclose(np.sort(e), np.sort(e2), rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(X.T @ (A[:, None] * X), np.eye(20), atol=1e-8)
        # the same invariant subspace: X2 lies in the span of X
        P = X.T @ (A[:, None] * X2)
        np.testing.assert_allclose(np.linalg.norm(P, axis=0), 1.0, atol=1e-8)
    # a basis array left over from another slice (here: garbage) changes nothing
    work = np.full((len(A), S._basis_columns(20)), np.nan, order="F")
    again = S._block_lanczos(W, A, 20, 400.0, np.random.default_rng(1), work)
    fresh = S._block_lanczos(W, A, 20, 400.0, np.random.default_rng(1))
    assert all(np.array_equal(x, y) for x, y in zip(again, fresh, strict=True))
    # too small a basis: None, and the slice goes to ARPACK
    monkeypatch.setattr(S, "BLOCK_BASIS", 0)
    assert S._block_lanczos(W, A, 20, 400.0, np.random.default_rng(1)) is None
    calls = []
    monkeypatch.setattr(S, "_lanczos", lambda *a: calls.append(a[2]) or (e2, X2))
    assert S._slice(W, A, None, 20, 400.0, v0, np.random.default_rng(1))[0] is e2 and calls == [20]


def test_spectrum_slices_with_a_gap_fall_back_to_one_run(mesh_a, spec, monkeypatch):
    # a slice that does not reach down to the previous one could miss an eigenvalue:
    # the spectrum is then computed in one run
    from sfop import spectrum as S

    monkeypatch.setattr(S, "SLICE_VERTICES", 0)
    monkeypatch.setattr(S, "SLICE_PAIRS", 10)
    monkeypatch.setattr(S, "SLICE_OVERLAP", 4)
    runs = []
    real_slice, real = S._slice, S._lanczos

    def gap(W, A, M, k, sigma, v0, rng, work):
        runs.append(k)  # the second slice far too high
        return real_slice(W, A, M, k, sigma * 3 if sigma > 0 else sigma, v0, rng, work)

    monkeypatch.setattr(S, "_slice", gap)
    monkeypatch.setattr(S, "_lanczos", lambda *a: runs.append(a[2]) or real(*a))
    out = spectrum(*mesh_a, k=60)
    assert runs == [14, 14, 60]  # two slices, then one run of 60
    np.testing.assert_allclose(out.evals[1:], spec.evals[1:], rtol=1e-9)


def test_eigenvectors_row_major_computed_and_from_cache(spec):
    from sfop.shape import Shape

    assert spec.evecs.flags["C_CONTIGUOUS"]
    shape = Shape(spectrum=spec, descriptors=np.zeros((spec.n_vertices, 1)))
    z = shape.to_arrays()
    z["evecs"] = np.asfortranarray(z["evecs"])  # an entry written column-major
    back = Shape.from_arrays(z)
    assert back.spectrum.evecs.flags["C_CONTIGUOUS"]
    np.testing.assert_array_equal(back.spectrum.evecs, spec.evecs)
