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
from scipy.sparse.linalg import eigsh, ArpackError, ArpackNoConvergence

from .errors import InputError, SpectrumError

log = logging.getLogger("sfop")


@dataclasses.dataclass
class Spectrum:
    """Spectral data of one shape (all on the unit-area copy of the mesh).

    Attributes
    ----------
    vertices : (n, 3) float64, vertex positions scaled to unit area (and centred).
    faces : (m, 3) int64.
    evals : (k,) float64, ascending, first one ~0.
    evecs : (n, k) float64, A-orthonormal.
    mass : (n,) float64, the lumped mass (diagonal of A); sums to 1.
    scale : float, the factor the input vertices were multiplied by.
    """
    vertices: np.ndarray
    faces: np.ndarray
    evals: np.ndarray
    evecs: np.ndarray
    mass: np.ndarray
    scale: float

    @property
    def n_vertices(self):
        return self.vertices.shape[0]

    @property
    def k(self):
        return self.evals.shape[0]


def laplacian(V, F):
    """Cotangent stiffness ``W`` (n, n, PSD, csc) and lumped Voronoi mass ``A`` (n,) of (V, F)."""
    import igl
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    W = -igl.cotmatrix(V, F)
    A = igl.massmatrix(V, F, igl.MASSMATRIX_TYPE_VORONOI).diagonal()
    return sp.csc_matrix(W), np.asarray(A, dtype=np.float64)


def face_normals_areas(V, F):
    """Unit face normals (m, 3) and face areas (m,)."""
    cross = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    dbl = np.linalg.norm(cross, axis=1)
    return cross / dbl[:, None], 0.5 * dbl


def gradient_operator(V, F):
    """Sparse (3m, n) per-face gradient: rows c*m + t hold component c on face t.

    The gradient of the hat function of corner i is (n x e_i) / (2 area), e_i the
    edge opposite the corner, counter-clockwise.
    """
    m, n = len(F), len(V)
    normals, areas = face_normals_areas(V, F)
    v = [V[F[:, i]] for i in range(3)]
    rows, cols, vals = [], [], []
    for corner in range(3):
        e = v[(corner + 2) % 3] - v[(corner + 1) % 3]
        g = np.cross(normals, e) / (2 * areas)[:, None]
        for c in range(3):
            rows.append(c * m + np.arange(m))
            cols.append(F[:, corner])
            vals.append(g[:, c])
    return sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                         shape=(3 * m, n))


def unit_area(V, F):
    """Return ``(V', s)``: V centred at its area-weighted centroid and scaled by s so area is 1."""
    V = np.asarray(V, dtype=np.float64)
    tri = V[F]
    cross = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    areas = 0.5 * np.linalg.norm(cross, axis=1)
    total = areas.sum()
    centre = (areas[:, None] * tri.mean(axis=1)).sum(axis=0) / total
    s = 1.0 / np.sqrt(total)
    return (V - centre) * s, s


def spectrum(V, F, k=200, name="mesh"):
    """Compute the first ``k`` Laplace-Beltrami eigenpairs of a mesh.

    Parameters
    ----------
    V : (n, 3) float array. F : (m, 3) int array (validated by ``io.validate_mesh``).
    k : number of eigenpairs; must be below the vertex count.
    name : used in error messages.

    Returns
    -------
    Spectrum
    """
    n = len(V)
    if not isinstance(k, (int, np.integer)) or k < 2:
        raise InputError(f"k must be an integer >= 2, got {k!r}")
    if k >= n:
        raise InputError(f"{name}: mesh too small for k={k}: it has {n} vertices "
                         f"(k must be below the vertex count)")
    Vn, s = unit_area(V, F)
    W, A = laplacian(Vn, F)
    if not np.isfinite(W.data).all() or not np.isfinite(A).all() or (A <= 0).any():
        raise SpectrumError(f"{name}: the cotangent Laplacian is not finite "
                            f"(degenerate faces?)")
    M = sp.diags(A).tocsc()
    try:
        evals, evecs = eigsh(W, k=int(k), M=M, sigma=-0.01, which="LM", tol=0)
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
    return Spectrum(vertices=Vn, faces=np.asarray(F, dtype=np.int64), evals=evals,
                    evecs=evecs, mass=A, scale=s)
