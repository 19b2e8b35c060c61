"""Step 4b: SFOP refinement (Spectral Filter Operator Preservation).

Given a point map, ``C_pi = Phi_a^+ Pi Phi_b``; the refined map is the exact
least-squares minimiser of ``sum_s ||C h_s(L_b) - h_s(L_a) C_pi||_F^2``:

    C = (sum_s h_s(L_a) C_pi h_s(L_b)) G(L_b)^-1,    G = sum_s h_s^2,

i.e. the element-wise mask ``W_ij = sum_s h_s(l^a_i) h_s(l^b_j) / G(l^b_j)`` on
``C_pi``. Then the point map is recomputed from C, and so on.
"""

import logging

import numpy as np

from .errors import FilterBankError
from .pointmap import fmap_from_pointmap, guided_pointmap, pointmap_from_fmap

log = logging.getLogger("sfop")

G_RTOL = 1e-12


def sfop_mask(Ha, Hb, where="filter bank"):
    """The SFOP mask W (k_a, k_b) from filter values Ha (S, k_a) on a and Hb (S, k_b) on b.

    Raises FilterBankError if G = sum_s Hb^2 vanishes (relative to its maximum)
    at some eigenvalue of b: the refinement is then undefined.
    """
    Ha = np.atleast_2d(np.asarray(Ha, dtype=np.float64))
    Hb = np.atleast_2d(np.asarray(Hb, dtype=np.float64))
    G = np.sum(Hb**2, axis=0)
    bad = ~np.isfinite(G) | (G <= G_RTOL * np.max(G, initial=0.0))
    if bad.any() or not np.isfinite(Ha).all():
        j = int(np.flatnonzero(bad)[0]) if bad.any() else -1
        detail = (
            f"sum of squared filters G vanishes at eigenvalue index {j} of the target"
            if j >= 0
            else "filter values are not finite"
        )
        raise FilterBankError(
            f"{where}: {detail}; every eigenvalue used needs some filter that is non-zero there"
        )
    return (Ha.T @ Hb) / G[None, :]


def stage_mask(stage, evals_a, evals_b, size, where="filter bank"):
    """SFOP mask of ``stage`` at spectral ``size`` for the two spectra."""
    lam_a, lam_b = stage.lam_max(evals_a, evals_b, size)
    Ha = stage.bank(evals_a[:size], lam_a)
    Hb = stage.bank(evals_b[:size], lam_b)
    return sfop_mask(Ha, Hb, where=where)


def refine(p2p, spec_a, spec_b, schedule, nn_method="auto", samples=None, dense=True, guided=True):
    """Run a refinement schedule from an initial point map.

    Parameters
    ----------
    p2p : (n_a,) int, initial map a -> b (vertex indices of b).
    spec_a, spec_b : :class:`sfop.spectrum.Spectrum` with at least
        ``schedule.k_max`` eigenpairs (larger sizes are clipped).
    schedule : :class:`sfop.filters.Schedule`.
    samples : optional (idx_a, idx_b) vertex subsets. The iterations then run on
        the samples only (``C_pi`` by least squares on the sampled rows, nearest
        neighbours among the samples of b), and ``p2p`` may be given either
        dense (n_a,) or on the samples (len(idx_a),); the map returned is
        dense, from the last C, unless ``dense`` is False (then it is the map of
        the samples of a, as vertex indices of b). With samples, the dense map
        is searched near the samples' matches (``guided``, linear cost, see
        :func:`sfop.pointmap.guided_pointmap`) or among all of b.

    Returns
    -------
    p2p : (n_a,) int, the refined map. C : the last functional map (k, k).
    """
    k_avail = min(spec_a.k, spec_b.k)
    Ea, Eb = spec_a.evecs, spec_b.evecs
    if samples is None:
        ia, ib = None, None
        cur = np.asarray(p2p, dtype=np.int64)
    else:
        ia, ib = (np.asarray(s, dtype=np.int64) for s in samples)
        cur = np.asarray(p2p, dtype=np.int64)
        if len(cur) == spec_a.n_vertices and len(ia) != spec_a.n_vertices:
            cur = cur[ia]
        # as indices into b's vertices: keep only those among the samples of b
        pos = np.full(spec_b.n_vertices, -1, dtype=np.int64)
        pos[ib] = np.arange(len(ib))
        if (pos[cur] < 0).any():
            # dense initial map onto non-sampled vertices: snap to the nearest sample of b
            from .pointmap import nearest_neighbors

            snap = nearest_neighbors(spec_b.vertices, spec_b.vertices[ib], "kdtree")
            cur = ib[snap[cur]]
    if ia is not None:
        # least squares on the sampled rows at every size from one Gram matrix (the
        # samples are well spread, so it is well conditioned)
        k_top = min(max((sz for _, sz in schedule.steps()), default=1), k_avail)
        Es = Ea[ia, :k_top]
        Gs = Es.T @ Es  # normal equations: leading blocks serve every smaller size
    # single-precision copies for the nearest-neighbour searches, made once
    nn_a = (Ea if ia is None else Ea[ia]).astype(np.float32)
    nn_b = (Eb if ib is None else Eb[ib]).astype(np.float32)
    masks = {}
    C = None
    fixed = None  # (stage, size) at which the map stopped changing
    back = None  # the reverse map b -> a, for bidirectional stages
    for stage, size in schedule.steps():
        size = min(size, k_avail)
        key = (id(stage), size)
        if key == fixed:
            continue
        if key not in masks:
            idx = schedule.stages.index(stage)
            masks[key] = stage_mask(
                stage, spec_a.evals, spec_b.evals, size, where=f"{schedule.name}: stages[{idx}]"
            )
        if ia is None and stage.params.get("bidirectional"):
            # average the map's functional map with the transpose of the reverse map's
            C_ab = fmap_from_pointmap(cur, Ea, spec_a.mass, Eb, size, size)
            if back is None:
                back = pointmap_from_fmap(C_ab.T, nn_b, nn_a, method=nn_method)
            C_pi = 0.5 * (C_ab + fmap_from_pointmap(back, Eb, spec_b.mass, Ea, size, size).T)
            C = C_pi * masks[key]
            new = pointmap_from_fmap(C, nn_a, nn_b, method=nn_method)
            back = pointmap_from_fmap(C.T, nn_b, nn_a, method=nn_method)
        elif ia is None:
            C_pi = fmap_from_pointmap(cur, Ea, spec_a.mass, Eb, size, size)
            C = C_pi * masks[key]
            new = pointmap_from_fmap(C, nn_a, nn_b, method=nn_method)
        else:
            C_pi = np.linalg.solve(Gs[:size, :size], Es[:, :size].T @ Eb[cur, :size])
            C = C_pi * masks[key]
            new = ib[pointmap_from_fmap(C, nn_a, nn_b, method=nn_method)]
        if np.array_equal(new, cur):
            fixed = key
        cur = new
    if ia is not None and dense:
        if guided:
            cur = guided_pointmap(C, spec_a, spec_b, (ia, ib), cur)
        else:
            cur = pointmap_from_fmap(C, Ea, Eb, method=nn_method)
    return cur, C
