import numpy as np
import pytest

from sfop.errors import FilterBankError
from sfop.filters import parse_schedule
from sfop.refine import refine, sfop_mask, stage_mask
from sfop.spectrum import spectrum


def lstsq_refinement(C_pi, Ha, Hb):
    """Dense least squares of sum_s ||C diag(Hb_s) - diag(Ha_s) C_pi||^2 over vec(C)."""
    ka, kb = C_pi.shape
    rows, rhs = [], []
    for s in range(Ha.shape[0]):
        rows.append(np.kron(np.eye(ka), np.diag(Hb[s])))  # row-major vec(C D) = kron(I, D) vec(C)
        rhs.append((np.diag(Ha[s]) @ C_pi).ravel())
    c, *_ = np.linalg.lstsq(np.vstack(rows), np.concatenate(rhs), rcond=None)
    return c.reshape(ka, kb)


@pytest.mark.parametrize("seed", range(4))
def test_closed_form_equals_least_squares(seed):
    rng = np.random.default_rng(seed)
    S, ka, kb = rng.integers(1, 5), 7, 6
    Ha, Hb = rng.normal(size=(S, ka)), rng.normal(size=(S, kb))
    C_pi = rng.normal(size=(ka, kb))
    np.testing.assert_allclose(C_pi * sfop_mask(Ha, Hb), lstsq_refinement(C_pi, Ha, Hb), atol=1e-10)


def test_meyer_mask_rows_on_tight_frame():
    lam = np.sort(np.random.default_rng(0).uniform(0, 100, 40))
    st = parse_schedule(
        {"stages": [{"family": "meyer", "filters": 5, "sizes": 40, "lambda_max": 100.0}]}
    ).stages[0]
    Hb = st.bank(lam, 100.0)
    np.testing.assert_allclose((Hb**2).sum(axis=0), 1.0, atol=1e-12)
    W = stage_mask(st, lam, lam, 40)
    np.testing.assert_allclose(W, Hb.T @ Hb)  # G == 1: the mask is the plain Gram matrix
    np.testing.assert_allclose(np.diag(W), 1.0, atol=1e-12)


def test_zoomout_mask_is_all_ones():
    lam = np.linspace(0, 10, 12)
    st = parse_schedule({"stages": [{"family": "zoomout", "sizes": 12}]}).stages[0]
    np.testing.assert_array_equal(stage_mask(st, lam, lam, 12), np.ones((12, 12)))


@pytest.mark.parametrize(
    "stage",
    [
        {"family": "heat", "times": [1e6], "relative": True, "sizes": 20},
        {"family": "jacobi", "order": 2, "coefficients": [[0.0, 0.0, 0.0]], "sizes": 20},
    ],
)
def test_vanishing_G_is_refused(stage):
    lam = np.linspace(0, 50, 20)
    st = parse_schedule({"stages": [stage]}).stages[0]
    with pytest.raises(FilterBankError, match="G vanishes at eigenvalue index"):
        stage_mask(st, lam, lam, 20, where="bank.json: stages[0]")


def test_refine_fixed_point_of_identity(mesh_a):
    spec = spectrum(*mesh_a, k=40)
    n = spec.n_vertices
    sched = parse_schedule({"stages": [{"family": "meyer", "filters": 4, "sizes": 40, "iterations": 3}]})
    p2p, C = refine(np.arange(n), spec, spec, sched)
    np.testing.assert_array_equal(p2p, np.arange(n))
    np.testing.assert_allclose(
        C, np.eye(40) * stage_mask(sched.stages[0], spec.evals, spec.evals, 40), atol=1e-8
    )


def test_refinements_sharing_masks_evaluate_each_once(mesh_a, monkeypatch):
    # a masks dict passed to several refinements between the same spectra keeps each
    # step's mask: the filter banks are evaluated once per (stage, size), the maps are
    # those of refinements with their own masks, and other spectra get masks of their own
    import sfop.refine as R

    spec = spectrum(*mesh_a, k=40)
    other = spectrum(mesh_a[0] * np.array([1.0, 1.2, 0.9]), mesh_a[1], k=40)
    zoomout = {"family": "zoomout", "sizes": {"start": 10, "stop": 30, "step": 10}}
    meyer = {"family": "meyer", "filters": 4, "sizes": 40, "iterations": 2}
    sched = parse_schedule({"stages": [zoomout, meyer]})
    rng = np.random.default_rng(5)
    n = spec.n_vertices
    starts = [np.where(rng.random(n) < 0.05, rng.integers(0, n, n), np.arange(n)) for _ in range(2)]
    alone = [refine(p, spec, other, sched) for p in starts]
    calls = []
    real = R.stage_mask
    monkeypatch.setattr(R, "stage_mask", lambda *a, **kw: calls.append(a[3]) or real(*a, **kw))
    masks = {}
    shared = [refine(p, spec, other, sched, masks=masks) for p in starts]
    assert sorted(calls) == [10, 20, 30, 40] and len(masks) == 4
    for (p1, C1), (p2, C2) in zip(alone, shared, strict=True):
        assert np.array_equal(p1, p2) and np.array_equal(C1, C2)
    refine(starts[0], other, spec, sched, masks=masks)  # the other direction: its own masks
    assert len(calls) == 8 and len(masks) == 8
