"""Evaluation: geodesic error of a point map against ground truth.

Geodesic distances by the heat method (Crane et al. 2013) on the target mesh,
solved for many sources at once with one sparse factorisation, in blocks of
sources: never a dense n x n matrix. Only the sources that the ground truth
needs are solved.
"""

import dataclasses

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import splu

from .errors import InputError
from .geometry import face_normals_areas, gradient_operator
from .spectrum import laplacian

THRESHOLDS = (0.01, 0.025, 0.05, 0.1, 0.25)


class HeatGeodesics:
    """Heat-method geodesic distances on one mesh, factorised once.

    V (n, 3), F (m, 3). ``t_factor`` scales the time step t = t_factor * h^2,
    h the mean edge length.
    """

    def __init__(self, V, F, t_factor=1.0):
        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        W, A = laplacian(self.V, self.F)
        e = self.V[self.F[:, [1, 2, 0]]] - self.V[self.F]
        h = np.linalg.norm(e, axis=2).mean()
        t = t_factor * h * h
        self._heat = splu(sp.csc_matrix(sp.diags(A) + t * W))
        self._poisson = splu(sp.csc_matrix(W + 1e-8 * A.sum() / len(A) / (h * h) * sp.diags(A)))
        self.area = float(A.sum())
        self._G = gradient_operator(self.V, self.F)
        areas = face_normals_areas(self.V, self.F)[1]
        self._div = (self._G.T @ sp.diags(np.tile(areas, 3))).tocsr()

    def distances(self, sources):
        """Distances (len(sources), n) from each source vertex to every vertex."""
        sources = np.asarray(sources, dtype=np.int64)
        n, m = len(self.V), len(self.F)
        rhs = np.zeros((n, len(sources)))
        rhs[sources, np.arange(len(sources))] = 1.0
        U = self._heat.solve(rhs)
        grad = (self._G @ U).reshape(3, m, len(sources))
        # unit vectors; rescale by the largest component first, since far from the
        # source u is ~1e-170 and squaring its gradient would underflow to zero
        big = np.abs(grad).max(axis=0)
        X = grad / np.where(big > 0, big, 1.0)[None]
        X /= np.maximum(np.linalg.norm(X, axis=0), 1e-300)[None]
        # weak Poisson problem  W phi = int <X, grad psi_v>, with X pointing away from the source
        b = self._div @ (-X).reshape(3 * m, len(sources))
        phi = self._poisson.solve(b)
        phi -= phi[sources, np.arange(len(sources))][None, :]
        return np.maximum(phi, 0.0).T

    def pair_distances(self, src, dst, block=128):
        """d(src[i], dst[i]) for arrays of vertex indices, solving each distinct source once."""
        src = np.asarray(src, dtype=np.int64)
        dst = np.asarray(dst, dtype=np.int64)
        uniq, inv = np.unique(src, return_inverse=True)
        out = np.empty(len(src))
        for start in range(0, len(uniq), block):
            rows = self.distances(uniq[start : start + block])
            sel = (inv >= start) & (inv < start + block)
            out[sel] = rows[inv[sel] - start, dst[sel]]
        return out

    def diameter(self, sweeps=3):
        """Approximate geodesic diameter by repeated farthest-point sweeps."""
        s, best = 0, 0.0
        for _ in range(sweeps):
            d = self.distances([s])[0]
            s = int(np.argmax(d))
            best = max(best, float(d[s]))
        return best


@dataclasses.dataclass
class Evaluation:
    """Per-point geodesic errors (normalised) of one map, with summary statistics."""

    errors: np.ndarray
    normalization: str
    scale: float
    errors_sym: np.ndarray = None

    @property
    def mean(self):
        return float(self.errors.mean())

    def summary(self, curve_points=101, curve_max=0.25):
        """Dict: mean, median, share under each threshold, cumulative curve."""
        th = np.linspace(0.0, curve_max, curve_points)
        out = {
            "n_points": int(len(self.errors)),
            "normalization": self.normalization,
            "mean": self.mean,
            "median": float(np.median(self.errors)),
            "max": float(self.errors.max()),
            "share_under": {f"{t:g}": float((self.errors <= t).mean()) for t in THRESHOLDS},
            "curve": {
                "thresholds": th.round(6).tolist(),
                "share": [float((self.errors <= t).mean()) for t in th],
            },
        }
        if self.errors_sym is not None:
            out["mean_sym"] = float(self.errors_sym.mean())
            out["symmetric_flip"] = bool(self.is_flip)
        return out

    @property
    def is_flip(self):
        """True when the map is closer to the mirrored ground truth than to the true one."""
        return self.errors_sym is not None and self.errors_sym.mean() < self.errors.mean()


def geodesic_error(p2p, V_b, F_b, gt_a, gt_b, gt_b_sym=None, normalize="area", geo=None):
    """Geodesic error of the map a -> b on ground-truth pairs (gt_a[k], gt_b[k]).

    Parameters
    ----------
    p2p : (n_a,) int map a -> b. V_b (n_b, 3), F_b : target mesh.
    gt_a, gt_b : (p,) 0-based vertex indices of corresponding points.
    gt_b_sym : optional (p,) mirrored ground truth on b, to detect symmetric flips.
    normalize : "area" (divide by sqrt(area of b)) or "diameter" (geodesic diameter).
    geo : optional precomputed :class:`HeatGeodesics` of b.

    Returns
    -------
    Evaluation (errors are fractions; multiply by 100 for the published tables).
    """
    p2p = np.asarray(p2p, dtype=np.int64)
    gt_a = np.asarray(gt_a, dtype=np.int64)
    gt_b = np.asarray(gt_b, dtype=np.int64)
    if gt_a.shape != gt_b.shape:
        raise InputError(f"ground truth: {len(gt_a)} points on a but {len(gt_b)} on b")
    if len(gt_a) == 0:
        raise InputError("ground truth is empty")
    if gt_a.min() < 0 or gt_a.max() >= len(p2p):
        raise InputError(f"ground truth on a: index out of range for a mesh with {len(p2p)} vertices")
    if gt_b.min() < 0 or gt_b.max() >= len(V_b):
        raise InputError(f"ground truth on b: index out of range for a mesh with {len(V_b)} vertices")
    if normalize not in ("area", "diameter", "none"):
        raise InputError(f"normalize must be 'area', 'diameter' or 'none', got {normalize!r}")
    geo = geo or HeatGeodesics(V_b, F_b)
    scale = {"area": np.sqrt(geo.area), "none": 1.0}.get(normalize) or geo.diameter()
    # distances are symmetric: solve from the ground-truth points of b (few distinct sources)
    err = geo.pair_distances(gt_b, p2p[gt_a]) / scale
    err_sym = None
    if gt_b_sym is not None:
        err_sym = geo.pair_distances(np.asarray(gt_b_sym, dtype=np.int64), p2p[gt_a]) / scale
    return Evaluation(errors=err, normalization=normalize, scale=float(scale), errors_sym=err_sym)
