"""Step 2b: the descriptor-preserving functional map (the initial map).

Minimises, over C (k0, k0) mapping coefficients on b to coefficients on a,

    w_d ||C P_b - P_a||^2                          descriptor preservation
  + w_l sum_ij C_ij^2 (lambda^b_j - lambda^a_i)^2   Laplacian commutativity
  + w_c sum_f ||C X_b,f - X_a,f C||^2               descriptor commutativity
  + w_o sum_f ||C Q_b,f - s Q_a,f C||^2             orientation (Ren et al. 2018)

with P = Phi^+ D, X_f = Phi^+ diag(f) Phi and Q_f = Phi^+ O_f Phi where O_f is
g -> <n x grad f, grad g>; s = +1 preserves orientation, s = -1 reverses it.
Each term is divided by the mean of its Hessian's diagonal (its average value on
unit-norm C), so only the ratios of the weights matter. The energy is quadratic,
so the exact minimiser is one dense SPD solve in the k0^2 entries of C.

Matrices are vectorised row-major: ``vec(A X B) = kron(A, B^T) vec(X)``.
"""

import dataclasses

import numpy as np
import scipy.linalg
import scipy.linalg.lapack

from .constants import DEFAULT_WEIGHTS
from .geometry import face_normals_areas, gradient_operator


def face_gradients(V, F, U):
    """Per-face gradients of per-vertex functions.

    V (n, 3), F (m, 3), U (n, d) -> (m, 3, d): the gradient of each column of U,
    constant on each face. Also returns unit face normals (m, 3) and areas (m,).
    """
    normals, areas = face_normals_areas(V, F)
    grad = (gradient_operator(V, F) @ U).reshape(3, len(F), -1).transpose(1, 0, 2)
    return grad, normals, areas


def orientation_operators(V, F, evecs, D, block=2048):
    """Reduced orientation operators Q_f = Phi^T Fv O_f Phi, one per descriptor.

    V (n, 3), F (m, 3), evecs (n, k0), D (n, d) -> (d, k0, k0). The vertex
    averaging of O_f by face areas cancels the mass matrix of Phi^+. Faces are
    taken ``block`` at a time (what a block needs stays in cache): per face the
    (d, 3) rotated descriptor gradients times the (3, k0) basis gradients, then
    one product with the block's averaging rows for all descriptors at once.
    """
    grad_phi, normals, areas = face_gradients(V, F, evecs)  # (m, 3, k0)
    grad_d, _, _ = face_gradients(V, F, D)  # (m, 3, d)
    rot = np.cross(normals[:, :, None], grad_d, axis=1).transpose(0, 2, 1).copy()  # n x grad f, (m, d, 3)
    m, d, k0 = len(F), D.shape[1], evecs.shape[1]
    Q = np.zeros((k0, d * k0))
    E = np.empty((min(block, m), d, k0))
    for s in range(0, m, block):
        t = slice(s, min(s + block, m))
        Ft = F[t]
        B = (areas[t] / 3.0)[:, None] * (evecs[Ft[:, 0]] + evecs[Ft[:, 1]] + evecs[Ft[:, 2]])  # (b, k0)
        Et = np.matmul(rot[t], grad_phi[t], out=E[: t.stop - s])  # <n x grad f, grad phi_k>, (b, d, k0)
        Q += B.T @ Et.reshape(len(Et), d * k0)
    return Q.reshape(k0, d, k0).transpose(1, 0, 2).copy()


def multiplication_operators(evecs, mass, D):
    """Reduced multiplication operators X_f = Phi^T A diag(f) Phi: (d, k0, k0)."""
    Pw = evecs * mass[:, None]
    return np.stack([Pw.T @ (evecs * D[:, [f]]) for f in range(D.shape[1])])


def _add_eye_kron(H, M, k):
    """H += kron(I_k, M) in place (block diagonal), without forming the Kronecker product."""
    m = M.shape[0]
    for i in range(k):
        H[i * m : (i + 1) * m, i * m : (i + 1) * m] += M


def _add_kron_eye(H, M, k):
    """H += kron(M, I_k) in place."""
    H4 = H.reshape(M.shape[0], k, M.shape[0], k)
    for j in range(k):
        H4[:, j, :, j] += M


def _cross(Oa, Ob, dtype=np.float64):
    """sum_f kron(Oa_f, Ob_f) plus its transpose, (k_a k_b, k_a k_b), in row-major vec(C).

    Entry ((i,j),(k,l)) is sum_f Oa_f[i,k] Ob_f[j,l] + Oa_f[k,i] Ob_f[l,j]: one
    matrix product per row block i of the stacked operators and their transposes,
    written in place (no pass over the whole matrix to transpose or symmetrise it),
    computed in ``dtype``.
    """
    k_a, k_b = Oa.shape[1], Ob.shape[1]
    A = np.concatenate([Oa, Oa.transpose(0, 2, 1)]).astype(dtype, copy=False)  # (2d, k_a, k_a)
    B = np.concatenate([Ob, Ob.transpose(0, 2, 1)]).reshape(len(A), -1).astype(dtype, copy=False)
    out = np.empty((k_a, k_b, k_a, k_b), dtype=dtype)
    for i in range(k_a):
        out[i] = (A[:, i, :].T @ B).reshape(k_a, k_b, k_b).transpose(1, 0, 2)
    return out.reshape(k_a * k_b, k_a * k_b)


@dataclasses.dataclass
class Commutator:
    """A commutator term's Hessian in factored form, (n, n) with n = k_a k_b, row-major vec(C).

    H = coef * cross + kron(I_{k_a}, left) + kron(right, I_{k_b}). ``cross`` is
    ``_cross(Oa, Ob)`` in single precision, what the Cholesky's single-precision
    matrix is assembled from (the solve's residuals and a double-precision matrix
    come from the operators), shared between terms and sizes and never written;
    keeping it apart from its coefficient saves a pass over (and a copy of) the n x n
    matrix per term. ``left`` (k_b, k_b), ``right`` (k_a, k_a). ``Oa`` (d, k_a, k_a),
    ``Ob`` (d, k_b, k_b): the operators ``cross`` is made of.
    """

    cross: np.ndarray
    coef: float
    left: np.ndarray
    right: np.ndarray
    Oa: np.ndarray
    Ob: np.ndarray

    def scaled(self, s):
        """The same term times s."""
        return Commutator(self.cross, self.coef * s, self.left * s, self.right * s, self.Oa, self.Ob)

    def apply_cross(self, X):
        """``cross @ vec(X)`` as a (k_a, k_b) matrix, from the operators:
        sum_f Oa_f X Ob_f^T + Oa_f^T X Ob_f (a few small products, not a pass over
        the n x n matrix)."""
        Oa, Ob = self.Oa, self.Ob
        return (Oa @ X @ Ob.transpose(0, 2, 1) + Oa.transpose(0, 2, 1) @ X @ Ob).sum(axis=0)

    def cross_matrix(self, dtype):
        """``cross`` in ``dtype``: the stored single-precision one, or computed again
        from the operators in double precision."""
        return self.cross if dtype == self.cross.dtype else _cross(self.Oa, self.Ob, dtype)

    def trace(self):
        """The trace of H in double precision (the cross term's diagonal is
        2 sum_f Oa_f[i,i] Ob_f[j,j])."""
        k_a, k_b = len(self.right), len(self.left)
        cross = 2.0 * float(np.einsum("fii->f", self.Oa) @ np.einsum("fjj->f", self.Ob))
        return self.coef * cross + k_a * np.trace(self.left) + k_b * np.trace(self.right)

    def dense(self):
        """H as an (n, n) double-precision array."""
        H = self.coef * self.cross_matrix(np.float64)
        _add_eye_kron(H, self.left, len(self.right))
        _add_kron_eye(H, self.right, len(self.left))
        return H


def commutator_term(Ob, Oa, sign=1.0, cross=None):
    """The Hessian of sum_f ||C Ob_f - sign Oa_f C||^2 as a :class:`Commutator`.

    ``cross``: ``_cross(Oa, Ob, np.float32)`` when already known (it is the leading
    block of the same matrix for larger operators, see :func:`nested_fmap_terms`).
    """
    return Commutator(
        _cross(Oa, Ob, np.float32) if cross is None else cross,
        -float(sign),
        np.einsum("fij,fkj->ik", Ob, Ob),
        np.einsum("fji,fjk->ik", Oa, Oa),
        Oa,
        Ob,
    )


def _leading_block(cross, k_a, k_b, K_a, K_b):
    """The rows/columns of a (K_a K_b)^2 vec-matrix for the leading (k_a, k_b) block of C."""
    return np.ascontiguousarray(cross.reshape(K_a, K_b, K_a, K_b)[:k_a, :k_b, :k_a, :k_b]).reshape(
        k_a * k_b, k_a * k_b
    )


def fmap_terms(
    evals_a, evals_b, Pa, Pb, Xa=None, Xb=None, Qa=None, Qb=None, orientation_sign=1.0, crosses=None
):
    """The normalised quadratic terms of the energy, to combine with weights.

    Returns a dict name -> (H, g): the term is ``c^T H c - 2 g^T c + const`` in
    the row-major vec c of C, with H scaled to unit mean diagonal. H is stored
    compactly: a vector (its diagonal) for the Laplacian term, the (k_b, k_b)
    block B of H = kron(I_{k_a}, B) for the descriptor term, a :class:`Commutator`
    for the commutativity and orientation terms. g is None for the homogeneous terms.
    ``crosses``: optional {"commutativity": ..., "orientation": ...} ``_cross``
    matrices of these operators (internal, see :func:`nested_fmap_terms`).
    """
    k_a, k_b = len(evals_a), len(evals_b)
    n = k_a * k_b
    crosses = crosses or {}
    terms = {}
    B = Pb @ Pb.T
    s = np.trace(B) / k_b
    terms["descriptor"] = (B / s, (Pa @ Pb.T).ravel() / s)
    lap = ((evals_b[None, :] - evals_a[:, None]) ** 2).ravel()
    terms["laplacian"] = (lap / lap.mean(), None)
    for name, Oa, Ob, sign in (("commutativity", Xa, Xb, 1.0), ("orientation", Qa, Qb, orientation_sign)):
        if Oa is not None:
            H = commutator_term(Ob, Oa, sign=sign, cross=crosses.get(name))
            terms[name] = (H.scaled(n / H.trace()), None)
    return terms


def nested_fmap_terms(
    evals_a, evals_b, Pa, Pb, Xa=None, Xb=None, Qa=None, Qb=None, sizes=(), orientation_sign=1.0
):
    """``fmap_terms`` for the leading (k0, k0) blocks, for every k0 in ``sizes``.

    The operators' cross terms for a smaller size are the leading block of those
    for the largest one, so they are computed once. Returns {k0: terms}, equal to
    calling ``fmap_terms`` on the sliced operators for each size.
    """
    K = max(sizes)
    crosses = {}
    for name, Oa, Ob in (("commutativity", Xa, Xb), ("orientation", Qa, Qb)):
        if Oa is not None:
            crosses[name] = _cross(Oa[:, :K, :K], Ob[:, :K, :K], np.float32)
    out = {}
    for k0 in sorted(set(sizes), reverse=True):

        def cut(O, k0=k0):
            return None if O is None else O[:, :k0, :k0]

        sub = {name: (c if k0 == K else _leading_block(c, k0, k0, K, K)) for name, c in crosses.items()}
        out[k0] = fmap_terms(
            evals_a[:k0],
            evals_b[:k0],
            Pa[:k0],
            Pb[:k0],
            cut(Xa),
            cut(Xb),
            cut(Qa),
            cut(Qb),
            orientation_sign,
            crosses=sub,
        )
    return out


def _combine(terms, n, dtype=np.float64):
    """sum_t w_t coef_t cross_t, (n, n) of ``dtype``, in row blocks that stay in cache
    (no n x n temporaries)."""
    if not terms:
        return np.zeros((n, n), dtype=dtype)
    H = np.empty((n, n), dtype=dtype)
    crosses = [(w * t.coef, t.cross_matrix(dtype)) for w, t in terms]
    (c0, X0), rest = crosses[0], crosses[1:]
    step = max(1, 2**15 // n)
    for r in range(0, n, step):
        block = H[r : r + step]
        np.multiply(X0[r : r + step], c0, out=block)
        for c, X in rest:
            block += c * X[r : r + step]
    return H


def solve_fmap(terms, weights=None, shape=None):
    """Minimise the weighted sum of ``fmap_terms``; returns C of the given (k_a, k_b) shape."""
    w = dict(DEFAULT_WEIGHTS)
    w.update(weights or {})
    B, g = terms["descriptor"]
    n, k_b = len(g), B.shape[0]
    k_a = n // k_b
    used = [(w[name], t) for name, (t, _) in terms.items() if isinstance(t, Commutator) and w.get(name)]
    left = w["descriptor"] * B + sum(wt * t.left for wt, t in used)
    right = sum(wt * t.right for wt, t in used) if used else None
    diag = w["laplacian"] * terms["laplacian"][0] if w.get("laplacian") else np.zeros(n)
    trace = k_a * np.trace(w["descriptor"] * B) + diag.sum() + sum(wt * t.trace() for wt, t in used)
    diag = diag + 1e-10 * trace / n  # a tiny ridge: positive definite whatever the weights

    def dense(dtype):
        H = _combine(used, n, dtype)
        _add_eye_kron(H, left, k_a)
        if right is not None:
            _add_kron_eye(H, right, k_b)
        H[np.diag_indices(n)] += diag
        return H

    def matvec(x):  # H x in double precision, from the terms' factors
        X = x.reshape(k_a, k_b)
        Y = X @ left.T
        if right is not None:
            Y += right @ X
        for wt, t in used:
            Y += (wt * t.coef) * t.apply_cross(X)
        return Y.ravel() + diag * x

    # the single-precision matrix the Cholesky needs, built as such (the double one
    # only if single precision does not reach the answer); residuals from the factors
    c = _spd_solve(dense(np.float32), w["descriptor"] * g, matvec=matvec, dense=lambda: dense(np.float64))
    return c.reshape(shape) if shape else c


def _spd_solve(H, rhs, rtol=1e-12, rounds=5, matvec=None, dense=None):
    """x with H x = rhs, H (n, n) symmetric positive definite (C-ordered; may be overwritten).

    Cholesky in single precision (half the time of double), then iterative
    refinement with residuals in double precision until a correction is below
    ``rtol`` of x (each round shrinks the error by about cond(H) times single
    precision's epsilon); a matrix too ill-conditioned for that is solved in double
    precision. LAPACK is called directly (scipy.linalg.solve also estimates the
    condition number); H is symmetric, so its transpose is the Fortran-ordered
    matrix LAPACK wants, without a copy.

    H may be single precision (it is then factorised in place) when ``matvec``
    (x -> H x in double precision) and ``dense`` (() -> H in double precision, for
    the double solve) give the exact matrix; by default both are H itself.
    """
    lapack = scipy.linalg.lapack
    if H.dtype != np.float64 and (matvec is None or dense is None):
        raise ValueError("a single-precision H needs matvec and dense")
    if dense is None:

        def dense():
            return H

    matvec = matvec or H.__matmul__
    L32, info = lapack.spotrf(np.asarray(H.T, dtype=np.float32, order="F"), lower=0, overwrite_a=1, clean=0)
    if info == 0:
        x = np.zeros_like(rhs)
        r = rhs
        for _ in range(rounds):
            dx, info = lapack.spotrs(L32, r.astype(np.float32), lower=0)
            if info != 0 or not np.isfinite(dx).all():
                break
            x += dx
            if np.linalg.norm(dx) <= rtol * np.linalg.norm(x):
                return x
            r = rhs - matvec(x)
    _, x, info = lapack.dposv(dense().T, rhs, lower=0, overwrite_a=1, overwrite_b=0)
    if info != 0:
        raise np.linalg.LinAlgError(f"functional-map energy not positive definite (LAPACK info {info})")
    return x


def descriptor_fmap(
    evals_a, evals_b, Pa, Pb, Xa=None, Xb=None, Qa=None, Qb=None, weights=None, orientation_sign=1.0
):
    """Solve the quadratic functional-map energy exactly, in one call.

    The one-call form of :func:`fmap_terms` and :func:`solve_fmap`, for arrays that
    are not prepared shapes; :func:`sfop.init.initial_fmap` is the form the
    pipeline uses (operators memoised per shape, terms shared between candidates).

    Parameters
    ----------
    evals_a (k_a,), evals_b (k_b,) : eigenvalues.
    Pa (k_a, d), Pb (k_b, d) : descriptor coefficients Phi^+ D.
    Xa, Xb : (d', k, k) multiplication operators, or None to skip that term.
    Qa, Qb : (d', k, k) orientation operators, or None to skip that term.
    weights : dict with keys of ``DEFAULT_WEIGHTS``; missing keys take defaults.

    Returns
    -------
    C : (k_a, k_b) float64.
    """
    terms = fmap_terms(evals_a, evals_b, Pa, Pb, Xa, Xb, Qa, Qb, orientation_sign)
    return solve_fmap(terms, weights, shape=(len(evals_a), len(evals_b)))
