"""Evaluation: geodesic error of a point map against ground truth.

Geodesic distances by the heat method (Crane et al. 2013) on the intrinsic
Delaunay triangulation of the target (Sharp & Crane 2020), as potpourri3d
computes them: the plain cotangent heat method breaks down on poorly shaped
triangles (on TOSCA_r meshes, where 17% of the cotangent weights are negative,
its farthest distances came out at a seventh of the true ones). One solver per
target, factorised once; only the sources that the ground truth needs are solved.
"""

import dataclasses

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import InputError
from .geometry import face_normals_areas
from .io import ground_truth_pairs, read_ground_truth

THRESHOLDS = (0.01, 0.025, 0.05, 0.1, 0.25)


class Geodesics:
    """Geodesic distances on one triangle mesh, factorised once.

    V (n, 3), F (m, 3). Vertices of different connected components, and vertices
    in no triangle, are at infinite distance from each other. ``memo``: keep every
    row of distances solved, and solve :meth:`pair_distances` from its first
    argument always (the ground truth's side): the maps of many sources onto one
    target then cost one solve per ground-truth point in all (a FAUST_r target:
    5,000 rows, 200 MB).
    """

    def __init__(self, V, F, memo=False):
        import potpourri3d  # here: importing it takes a third of a second, and only evaluation needs it

        self.V = np.asarray(V, dtype=np.float64)
        self.F = np.asarray(F, dtype=np.int64)
        if self.F.ndim != 2 or self.F.shape[1] != 3 or len(self.F) == 0:
            raise InputError("geodesic distances need a triangle mesh (the target has no triangles)")
        self.area = float(face_normals_areas(self.V, self.F)[1].sum())
        used = np.unique(self.F)
        self._local = np.full(len(self.V), -1, dtype=np.int64)
        self._local[used] = np.arange(len(used))
        self._used = used
        self._rows = {} if memo else None
        n = len(self.V)
        edges = sp.coo_matrix(
            (np.ones(2 * len(self.F)), (self.F[:, :2].ravel(), self.F[:, 1:].ravel())), (n, n)
        )
        self._component = connected_components(edges, directed=False)[1]
        self._component[np.setdiff1d(np.arange(n), used)] = -1
        self._solver = potpourri3d.MeshHeatMethodDistanceSolver(self.V[used], self._local[self.F])

    def distances(self, sources):
        """Distances (len(sources), n) from each source vertex to every vertex."""
        sources = np.asarray(sources, dtype=np.int64)
        out = np.full((len(sources), len(self.V)), np.inf)
        for row, s in enumerate(sources):
            if self._local[s] >= 0:
                out[row, self._used] = self._solver.compute_distance(int(self._local[s]))
                out[row, self._component != self._component[s]] = np.inf
        out[np.arange(len(sources)), sources] = 0.0
        return out

    def pair_distances(self, src, dst):
        """d(src[i], dst[i]) for arrays of vertex indices, solved from each distinct
        ``src`` vertex once (the heat method is not exactly symmetric: a pair is
        always measured from the same side); a pair of one vertex is at 0 unsolved."""
        src = np.asarray(src, dtype=np.int64)
        dst = np.asarray(dst, dtype=np.int64)
        out = np.zeros(len(src))
        todo = np.flatnonzero(src != dst)
        src, dst = src[todo], dst[todo]
        if self._rows is not None:
            new = [s for s in np.unique(src).tolist() if s not in self._rows]
            for start in range(0, len(new), 256):
                block = new[start : start + 256]
                self._rows.update(zip(block, self.distances(block), strict=True))
            out[todo] = [self._rows[s][d] for s, d in zip(src.tolist(), dst.tolist(), strict=True)]
            return out
        uniq, inv = np.unique(src, return_inverse=True)
        for start in range(0, len(uniq), 256):
            rows = self.distances(uniq[start : start + 256])
            sel = (inv >= start) & (inv < start + 256)
            out[todo[sel]] = rows[inv[sel] - start, dst[sel]]
        return out

    def diameter(self, sweeps=3):
        """Approximate geodesic diameter by repeated farthest-point sweeps."""
        s, best = int(self._used[0]), 0.0
        for _ in range(sweeps):
            d = self.distances([s])[0]
            d[~np.isfinite(d)] = -1.0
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
    geo : optional precomputed :class:`Geodesics` of b.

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
    geo = geo or Geodesics(V_b, F_b)
    scale = {"area": np.sqrt(geo.area), "none": 1.0}.get(normalize) or geo.diameter()
    err = _checked(geo.pair_distances(gt_b, p2p[gt_a]), gt_b, p2p[gt_a]) / scale
    err_sym = None
    if gt_b_sym is not None:
        gt_b_sym = np.asarray(gt_b_sym, dtype=np.int64)
        err_sym = _checked(geo.pair_distances(gt_b_sym, p2p[gt_a]), gt_b_sym, p2p[gt_a]) / scale
    return Evaluation(errors=err, normalization=normalize, scale=float(scale), errors_sym=err_sym)


def _checked(d, src, dst):
    """``d``, or InputError naming a pair of target vertices with no path between them."""
    bad = np.flatnonzero(~np.isfinite(d))
    if len(bad):
        i = bad[0]
        raise InputError(
            f"target: no surface path between vertices {src[i]} and {dst[i]} "
            f"({len(bad)} ground-truth points; a vertex in no triangle?)"
        )
    return d


@dataclasses.dataclass
class GroundTruth:
    """Corresponding points of a pair: ``on_a[k]`` and ``on_b[k]`` are one point (0-based
    vertex indices); ``on_b_sym[k]`` is ``on_a[k]``'s left/right mirror on b, or None."""

    on_a: np.ndarray
    on_b: np.ndarray
    on_b_sym: np.ndarray = None


def read_pair_ground_truth(n_a, n_b, pairs=None, on_a=None, on_b=None, on_b_sym=None, base="auto"):
    """The :class:`GroundTruth` of a source of ``n_a`` and a target of ``n_b`` vertices,
    from files: ``pairs`` (two columns, or one column whose line i is the target vertex
    of source vertex i), or ``on_a`` and ``on_b`` (one vertex a line, row k the same
    point: FAUST/TOSCA ``.vts``), with the optional mirrored ``on_b_sym``. ``base``:
    as :func:`sfop.io.read_ground_truth`. Every index is checked; errors name the file.
    """
    if pairs is not None:
        ia, ib = ground_truth_pairs(read_ground_truth(pairs, base))
        _in_range(pairs, ia, n_a, "source")
        _in_range(pairs, ib, n_b, "target")
        return GroundTruth(ia, ib)
    ia = _vertex_list(on_a, base, n_a, "source")
    ib = _vertex_list(on_b, base, n_b, "target")
    if len(ia) != len(ib):
        raise InputError(f"{on_b}: {len(ib)} ground-truth rows but {on_a} has {len(ia)}")
    sym = None
    if on_b_sym is not None:
        sym = _vertex_list(on_b_sym, base, n_b, "target")
        if len(sym) != len(ib):
            raise InputError(f"{on_b_sym}: expected {len(ib)} in-range rows like the ground truth")
    return GroundTruth(ia, ib, sym)


def _in_range(path, idx, n, side):
    if idx.min() < 0 or idx.max() >= n:
        raise InputError(f"{path}: ground-truth index out of range for the {side} ({n} vertices)")


def _vertex_list(path, base, n, side):
    table = read_ground_truth(path, base)
    if table.shape[1] != 1:
        raise InputError(f"{path}: expected one vertex index per line, got {table.shape[1]} columns")
    _in_range(path, table[:, 0], n, side)
    return table[:, 0]
