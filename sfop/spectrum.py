"""Step 1: the Laplace-Beltrami spectrum of a mesh.

Cotangent stiffness ``W`` (positive semi-definite), lumped Voronoi mass ``A``,
both on the mesh scaled to unit total area, and the first ``k`` eigenpairs of
``W phi = lambda A phi`` by shift-invert Lanczos. Eigenvectors are
A-orthonormal: ``evecs.T @ A @ evecs = I``.
"""

import dataclasses
import logging

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import ArpackError, ArpackNoConvergence, eigsh, splu
from threadpoolctl import threadpool_limits

from .constants import BLOCK_BASIS, BLOCK_SIZE, BLOCK_TOL, SLICE_OVERLAP, SLICE_PAIRS, SLICE_VERTICES
from .errors import InputError, SpectrumError
from .geometry import unit_area

log = logging.getLogger("sfop")


@dataclasses.dataclass
class Spectrum:
    """Spectral data of one shape (all on the unit-area copy of the mesh).

    Attributes
    ----------
    vertices : (n, 3) float64, vertex positions scaled to unit area (and centred).
    faces : (m, 3) int64.
    evals : (k,) float64, ascending, first one ~0.
    evecs : (n, k) float64, A-orthonormal, C-contiguous (each vertex's row in one
        piece: the refinement gathers rows at every step).
    mass : (n,) float64, the lumped mass (diagonal of A); sums to 1.
    scale : float, the factor the input vertices were multiplied by.
    """

    vertices: np.ndarray
    faces: np.ndarray
    evals: np.ndarray
    evecs: np.ndarray
    mass: np.ndarray
    scale: float

    def __post_init__(self):
        # the eigensolvers return column-major vectors; row-major ones give the same
        # maps, an 80K pair's matching 11.3 s -> 10.7 s (FAUST_r 190: no change, 4.7 s)
        self.evecs = np.ascontiguousarray(self.evecs)

    @property
    def n_vertices(self):
        return self.vertices.shape[0]

    @property
    def k(self):
        return self.evals.shape[0]


LAPLACIANS = ("auto", "cotan", "robust", "delaunay")


def check_laplacian(kind):
    """Raise ``InputError`` unless ``kind`` is one of :data:`LAPLACIANS`."""
    if kind not in LAPLACIANS:
        raise InputError(f"laplacian must be one of {', '.join(LAPLACIANS)}, got {kind!r}")


def laplacian(V, F, kind="cotan"):
    """Stiffness ``W`` (n, n, PSD, csc) and lumped mass ``A`` (n,) of (V, F).

    kind : "cotan" (cotangent weights, Voronoi mass) or "robust": the same
        operator built from intrinsic edge lengths after *intrinsic
        mollification* (Sharp & Crane 2020): every length grows by the smallest
        delta that makes each triangle strictly satisfy the triangle inequality
        by 1e-4 of the mean edge, so zero-area and needle faces get finite weights
        and positive areas. Same vertices, same order.
        Or "delaunay": the intrinsic Delaunay Laplacian of the tufted cover (Sharp &
        Crane 2020, the ``robust-laplacian`` package, a dependency of sfop):
        non-negative edge weights on any triangulation, non-manifold meshes included.
    """
    import igl

    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    if kind == "cotan":
        W = -igl.cotmatrix(V, F)
        A = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI).diagonal()
    elif kind == "robust":
        l = igl.edge_lengths(V, F)  # (m, 3), opposite each corner
        margin = l.sum(axis=1, keepdims=True) - 2.0 * l  # l_j + l_k - l_i
        delta = max(0.0, 1e-4 * l.mean() - margin.min())
        l = np.ascontiguousarray(l + delta)
        W = -igl.cotmatrix_intrinsic(l, F)
        A = igl.massmatrix_intrinsic(l, F, igl.MASSMATRIX_TYPE_BARYCENTRIC).diagonal()
    elif kind == "delaunay":
        try:
            import robust_laplacian
        except ImportError:
            raise InputError(
                "laplacian 'delaunay' needs robust-laplacian, missing from this installation: "
                "pip install robust-laplacian"
            ) from None
        W, M = robust_laplacian.mesh_laplacian(V, F)
        A = M.diagonal()
    else:
        raise InputError(f"laplacian must be one of {', '.join(LAPLACIANS[1:])}, got {kind!r}")
    return sp.csc_matrix(W), np.asarray(A, dtype=np.float64)


def negative_weight_share(W):
    """Share of the edges of stiffness ``W`` whose weight is negative (a positive
    off-diagonal entry): obtuse, anisotropic triangles; 0 for an intrinsic Delaunay operator."""
    C = sp.triu(W, k=1).tocoo()
    return float((C.data > 0).mean()) if C.nnz else 0.0


def _valid(W, A):
    """Finite weights, positive mass and a non-negative diagonal.

    Negative cotangent weights on single edges (obtuse triangles) are common and
    harmless, so they alone do not count as invalid.
    """
    return bool(
        np.isfinite(W.data).all() and np.isfinite(A).all() and (A > 0).all() and (W.diagonal() >= 0).all()
    )


def spectrum(V, F, k=200, name="mesh", laplacian_kind="auto"):
    """Compute the first ``k`` Laplace-Beltrami eigenpairs of a mesh.

    Parameters
    ----------
    V : (n, 3) float array. F : (m, 3) int array (validated by ``io.validate_mesh``).
    k : number of eigenpairs; must be below the vertex count.
    name : used in error messages.
    laplacian_kind : "cotan", "robust", or "auto": cotangent, switching to the
        robust (mollified intrinsic) Laplacian (with a warning) when the cotangent one has
        non-finite weights, zero-area vertices or a negative diagonal. The
        vertices and their order never change.

    Returns
    -------
    Spectrum
    """
    n = len(V)
    if not isinstance(k, (int, np.integer)) or k < 2:
        raise InputError(f"k must be an integer >= 2, got {k!r}")
    if k >= n:
        raise InputError(
            f"{name}: mesh too small for k={k}: it has {n} vertices (k must be below the vertex count)"
        )
    check_laplacian(laplacian_kind)
    Vn, s = unit_area(V, F)
    kind = "cotan" if laplacian_kind == "auto" else laplacian_kind
    W, A = laplacian(Vn, F, kind)
    if laplacian_kind == "auto" and not _valid(W, A):
        log.warning(
            "%s: cotangent Laplacian is not valid (non-finite weights or zero-area "
            "vertices); using the robust (mollified intrinsic) Laplacian",
            name,
        )
        W, A = laplacian(Vn, F, "robust")
    if not np.isfinite(W.data).all() or not np.isfinite(A).all() or (A <= 0).any():
        raise SpectrumError(
            f"{name}: the {kind if laplacian_kind != 'auto' else 'robust'} "
            f"Laplacian is not finite or has zero-area vertices (degenerate faces?)"
        )
    evals, evecs = eigenpairs(W, A, k, name)
    return Spectrum(
        vertices=Vn, faces=np.asarray(F, dtype=np.int64), evals=evals, evecs=evecs, mass=A, scale=s
    )


def _lanczos(W, M, k, sigma, v0):
    """The k eigenpairs nearest ``sigma`` by shift-invert Lanczos (ARPACK)."""
    return eigsh(W, k=int(k), M=M, sigma=sigma, which="LM", tol=0, v0=v0)


def _gram_basis(G, drop):
    """Coefficients ``B = U diag(s)^-1/2`` with ``B^T G B = I``, over the eigenpairs
    ``(s, U)`` of the Gram matrix G (symmetrised) above ``drop`` times the largest;
    also ``(s, U)``. A basis whose Gram matrix is G times B is orthonormal."""
    s, U = np.linalg.eigh(0.5 * (G + G.T))
    keep = s > drop * max(s.max(), 0.0)
    return U[:, keep] / np.sqrt(s[keep]), s, U


def _a_orthonormal(Y, A, drop=1e-14):
    """An A-orthonormal basis of the columns of Y (n, b), and the Gram matrix's
    eigenpairs ``(s, U)`` (:func:`_gram_basis`)."""
    B, s, U = _gram_basis(Y.T @ (A[:, None] * Y), drop)
    return Y @ B, s, U


def _block_lanczos(W, A, k, sigma, rng, work=None):
    """The k eigenpairs nearest ``sigma`` by block shift-invert Lanczos, or None.

    The operator ``T = (W - sigma A)^-1 A`` is self-adjoint in the A inner product;
    its Krylov space is grown :data:`sfop.constants.BLOCK_SIZE` vectors at a time
    (one sparse solve with that many right-hand sides, a third of the cost per
    vector of single solves), each block A-orthogonalised against the two blocks
    before it (the Lanczos recurrence), then against all before it by matrix
    products (twice where that still takes most of a column's norm). Ritz pairs of
    ``H = Q^T A T Q`` are tested each block with the Lanczos residual
    ``||T x - mu x||_A``; the k of largest ``|mu|`` are returned once each is below
    :data:`sfop.constants.BLOCK_TOL` times ``|mu|``. None when the basis reaches
    :data:`sfop.constants.BLOCK_BASIS` times k (plus 8 blocks) first. Returns (evals (k,), evecs (n, k)).

    ``work``: an (n, c) column-major array to hold the basis (c >= :func:`_basis_columns`
    of k), shared by the slices of one spectrum: its memory is then written for the
    first time once, not once per slice (an 80K slice: 0.6 s of page faults -> 0.1 s).
    """
    n, b = len(A), BLOCK_SIZE
    cap = _basis_columns(k) - b
    lu = splu((W - sigma * sp.diags(A)).tocsc())
    if work is None or work.shape[0] != n or work.shape[1] < cap + b or not work.flags.f_contiguous:
        work = np.empty((n, cap + b), order="F")
    Q = work  # columns contiguous: Q[:, :m] goes to BLAS as it is
    H = np.zeros((cap + b, cap + b))
    Q[:, :b] = _a_orthonormal(rng.standard_normal((n, b)), A)[0]
    m = b
    while m + b <= cap:
        basis = Q[:, :m]
        Y = lu.solve(A[:, None] * Q[:, m - b : m])
        # the block three-term recurrence first (against the last two blocks), then one
        # pass against the whole basis, and a second one where that pass still took most
        # of a column's norm (an 80K slice: the second pass on 0 of 39 blocks, against
        # 39 of 39 without the recurrence first; 7.7 -> 5.6 s)
        lo = max(0, m - 2 * b)
        C = np.zeros((m, b))
        C[lo:] = Q[:, lo:m].T @ (A[:, None] * Y)
        Y -= Q[:, lo:m] @ C[lo:]
        before = np.einsum("ij,i,ij->j", Y, A, Y)
        C1 = basis.T @ (A[:, None] * Y)
        Y -= basis @ C1
        C += C1
        if (np.einsum("ij,i,ij->j", Y, A, Y) < 0.25 * before).any():
            C2 = basis.T @ (A[:, None] * Y)
            Y -= basis @ C2
            C += C2
        H[:m, m - b : m] = C
        X, s, U = _a_orthonormal(Y, A)
        mu, Z = np.linalg.eigh(0.5 * (H[:m, :m] + H[:m, :m].T))
        top = np.argsort(-np.abs(mu))[:k]
        # ||T x - mu x||_A of the Ritz vector x = Q z is ||Y z_last||_A
        res = np.sqrt(np.maximum(s, 0.0))[:, None] * (U.T @ Z[m - b : m, top])
        if m >= k + b and (np.linalg.norm(res, axis=0) <= BLOCK_TOL * np.abs(mu[top])).all():
            return sigma + 1.0 / mu[top], basis @ Z[:, top]
        if X.shape[1] < b:  # an invariant subspace found: go on from random vectors
            R = rng.standard_normal((n, b - X.shape[1]))
            for _ in range(2):
                R -= basis @ (basis.T @ (A[:, None] * R))
                R -= X @ (X.T @ (A[:, None] * R))
            X = np.hstack([X, _a_orthonormal(R, A)[0]])
            if X.shape[1] < b:
                return None
        Q[:, m : m + b] = X
        H[m : m + b, m - b : m] = X.T @ (A[:, None] * Y)
        m += b
    return None


def _basis_columns(k):
    """Columns of the largest block Lanczos basis for k eigenpairs (see :func:`_block_lanczos`)."""
    return BLOCK_BASIS * k + 9 * BLOCK_SIZE


def _slice(W, A, M, k, sigma, v0, rng, work=None):
    """The k eigenpairs nearest sigma: block Lanczos, or ARPACK where it does not converge.

    The block Lanczos runs on one BLAS thread: its products are thin (a few vectors
    against the basis) and the sparse solves' dense kernels small, so a second
    thread only adds synchronisation (an 80K body, two threads: 39.1 s against 28.0).
    """
    with threadpool_limits(limits=1, user_api="blas"):
        out = _block_lanczos(W, A, k, sigma, rng, work)
    if out is None:
        log.info("block Lanczos did not converge near %.4g; ARPACK for this slice", sigma)
        out = _lanczos(W, M, k, sigma, v0)
    return out


def _sliced(W, A, M, k, v0):
    """The first k eigenpairs in slices of :data:`sfop.constants.SLICE_PAIRS`: one
    shift-invert run per slice (:func:`_slice`), each centred above the top eigenvalue found so far
    (Weyl's law: eigenvalues grow about linearly) and overlapping it, then
    Rayleigh-Ritz on the union of the slices' vectors. None when a slice does not
    reach down to the previous one (an eigenvalue could be missed in between).

    Shift-invert finds every eigenvalue within its slice's interval, so with
    overlapping slices none below the top one is missed.
    """
    per = SLICE_PAIRS + SLICE_OVERLAP
    evals, blocks = [], []
    sigma, top = -0.01, -np.inf
    rng = np.random.default_rng(0)  # fixed: the same basis on every run
    work = np.empty((len(A), _basis_columns(per)), order="F")  # every slice's Lanczos basis
    while True:
        e, X = _slice(W, A, M, per, sigma, v0, rng, work)
        if blocks and e.min() >= top:
            return None
        evals.append(e)
        blocks.append(X)
        top = max(top, float(e.max()))
        # distinct eigenvalues found (the overlaps hold each twice; a double eigenvalue
        # counted once costs at most one slice more)
        found = np.unique(np.round(np.concatenate(evals) / top, 8))
        if len(found) >= k:
            break
        spacing = (found[-1] - found[0]) * top / (len(found) - 1)
        # centred so that the next slice reaches about SLICE_OVERLAP eigenvalues below top
        sigma = top + spacing * (SLICE_PAIRS - SLICE_OVERLAP) / 2
    Q = np.hstack(blocks)
    Wq = Q.T @ (W @ Q)
    Aq = Q.T @ (A[:, None] * Q)
    # an A-orthonormal basis of the union (the overlaps make it dependent), then its Ritz pairs
    B = _gram_basis(Aq, 1e-10)[0]
    ritz, Z = np.linalg.eigh(B.T @ (0.5 * (Wq + Wq.T)) @ B)
    if len(ritz) < k or ritz[k - 1] > top * (1 + 1e-9):
        return None
    return ritz[:k], Q @ (B @ Z[:, :k])


def eigenpairs(W, A, k, name="mesh"):
    """The first k eigenpairs of ``W phi = lambda A phi`` by shift-invert Lanczos.

    W (n, n) sparse PSD stiffness, A (n,) positive lumped mass. Returns evals (k,)
    ascending and >= 0, evecs (n, k) A-orthonormal. Above
    :data:`sfop.constants.SLICE_VERTICES` vertices the spectrum is computed in
    slices (:func:`_sliced`) by block Lanczos: the work of orthogonalising grows
    with the square of the Lanczos basis, so three slices of 75 cost less than one
    run of 200, and blocks of vectors turn the sparse solves and the
    orthogonalisation into products of matrices.
    """
    n = W.shape[0]
    M = sp.diags(A).tocsc()
    try:
        # a fixed start vector: ARPACK's own is random, which makes the basis of a
        # (near-)repeated eigenvalue, and so the map of a very symmetric shape, vary by run
        v0 = np.random.default_rng(0).standard_normal(n)
        out = None
        if n > SLICE_VERTICES and k >= 2 * SLICE_PAIRS:
            out = _sliced(W, A, M, k, v0)
            if out is None:
                log.info("%s: spectrum slices left a gap; one Lanczos run instead", name)
        evals, evecs = out if out is not None else _lanczos(W, M, k, -0.01, v0)
    except (ArpackError, ArpackNoConvergence, RuntimeError) as exc:
        raise SpectrumError(f"{name}: eigensolver failed ({str(exc).splitlines()[0][:120]})") from None
    order = np.argsort(evals)
    evals = np.asarray(evals[order], dtype=np.float64)
    evecs = np.asarray(evecs[:, order], dtype=np.float64)
    if not np.isfinite(evals).all() or not np.isfinite(evecs).all():
        raise SpectrumError(f"{name}: eigensolver returned non-finite values")
    # Re-normalise to A-orthonormality (ARPACK already is, up to rounding) and fix the
    # eigenvalue of constants at exactly >= 0.
    norms = np.sqrt(np.einsum("ij,i,ij->j", evecs, A, evecs))
    evecs /= norms
    evals = np.maximum(evals, 0.0)
    return evals, evecs
