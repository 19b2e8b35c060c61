"""Step 4b: SFOP refinement (Spectral Filter Operator Preservation).

Given a point map, ``C_pi = Phi_a^+ Pi Phi_b``; the refined map is the exact
least-squares minimiser of ``sum_s ||C h_s(L_b) - h_s(L_a) C_pi||_F^2``:

    C = (sum_s h_s(L_a) C_pi h_s(L_b)) G(L_b)^-1,    G = sum_s h_s^2,

i.e. the element-wise mask ``W_ij = sum_s h_s(l^a_i) h_s(l^b_j) / G(l^b_j)`` on
``C_pi``. Then the point map is recomputed from C, and so on.
"""

import dataclasses
import logging

import numpy as np

from .constants import LANDMARK_SEARCH
from .errors import FilterBankError
from .pointmap import _queries, fmap_from_pointmap, guided_pointmap, nearest_neighbors, pointmap_from_fmap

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


@dataclasses.dataclass
class _Level:
    """One resolution of a refinement: the vertices it runs on (None: every vertex)
    and what its steps reuse (single-precision search copies; with samples, the
    sampled rows of a's basis and their Gram matrix)."""

    ia: np.ndarray
    ib: np.ndarray
    qa: np.ndarray  # the blas search's queries [1, phi] of a's rows, float32, every size
    qb: np.ndarray  # and of b's (for the reverse maps)
    Es: np.ndarray = None
    Gs: np.ndarray = None
    pin_rows: np.ndarray = None  # the rows of the landmarks of a among the level's, and
    pin_to: np.ndarray = None  # their partners (vertices of b) that every step keeps
    fa: np.ndarray = None  # the level's rows of a's landmark features (distances), and
    fb: np.ndarray = None  # of b's: appended to the embeddings of the point-map search

    def pinned(self, new):
        """A step's map ``new`` (the level's rows) with the landmarks' rows kept."""
        if self.pin_rows is not None and len(self.pin_rows):
            new[self.pin_rows] = self.pin_to
        return new

    @property
    def nn_a(self):
        """a's rows of the basis in single precision (a view of the queries)."""
        return self.qa[:, 1:]

    @property
    def nn_b(self):
        return self.qb[:, 1:]

    def forward(self, C, nn_method):
        """The map of the level's rows of a among its rows of b from C (row indices);
        with landmark features, the search is in the embedding with them appended, scaled
        to weigh :data:`sfop.constants.LANDMARK_SEARCH` times the spectral part."""
        if self.fa is None:
            return pointmap_from_fmap(C, self.nn_a, self.nn_b, method=nn_method, queries=self.qa)
        ka, kb = C.shape
        w = np.float32(np.sqrt(LANDMARK_SEARCH * ka / self.fa.shape[1]))
        X = np.hstack([self.nn_a[:, :ka], w * self.fa])
        Y = np.hstack([self.nn_b[:, :kb] @ C.T.astype(np.float32), w * self.fb])
        return nearest_neighbors(X, Y, nn_method)

    def backward(self, Ct, nn_method):
        """The map of its rows of b among its rows of a from Ct (k_b, k_a)."""
        return pointmap_from_fmap(Ct, self.nn_b, self.nn_a, method=nn_method, queries=self.qb)


@dataclasses.dataclass
class Checkpoint:
    """A refinement's state after its steps below the schedule's largest size, or
    after its first stages (``refine(..., stop_after=)``).

    cur : the map of the samples of a then (vertex indices of b). C : the last
    functional map. pairs : the :class:`sfop.sampling.SamplePairs` it ran on. step : how many of the
    schedule's steps it had run. Filled in by :func:`refine` (``checkpoint=``); a
    refinement with the same schedule on the same samples (as ``coarse``, or as
    ``pairs`` when there is no coarse part) resumes from it (``resume=``)
    instead of repeating those steps.
    """

    cur: np.ndarray = None
    C: np.ndarray = None
    pairs: tuple = None
    step: int = 0


def _level(spec_a, spec_b, pairs, size_max, anchors=None):
    Ea, Eb = spec_a.evecs, spec_b.evecs
    if pairs is None:
        lv = _Level(None, None, _queries(Ea), _queries(Eb))
        if anchors is not None:
            lv.pin_rows, lv.pin_to = anchors.a, anchors.b
            lv.fa, lv.fb = _features(spec_a, spec_b, anchors)
        return lv
    ia, ib = (np.asarray(s, dtype=np.int64) for s in pairs)
    # least squares on the sampled rows at every size from one Gram matrix (the samples
    # are well spread, so it is well conditioned): leading blocks serve every smaller size
    Es = Ea[ia, :size_max]
    lv = _Level(ia, ib, _queries(Ea[ia]), _queries(Eb[ib]), Es, Es.T @ Es)
    if anchors is not None:
        # the landmarks among the samples (a match's samples include them)
        row = np.full(spec_a.n_vertices, -1, dtype=np.int64)
        row[ia] = np.arange(len(ia))
        on = row[anchors.a] >= 0
        lv.pin_rows, lv.pin_to = row[anchors.a][on], anchors.b[on]
        fa, fb = _features(spec_a, spec_b, anchors)
        lv.fa, lv.fb = fa[ia], fb[ib]
    return lv


def _features(spec_a, spec_b, anchors):
    """The landmark features of every vertex of a and of b: their distances to the
    landmarks (:meth:`sfop.landmarks.Landmarks.distances`), float32 (n, L)."""
    return tuple(d.astype(np.float32) for d in anchors.distances(spec_a, spec_b))


def _onto(cur, level, spec_a, spec_b):
    """A map ``cur`` (dense (n_a,), or of the level's samples of a) as the level's
    map: for its samples of a, onto its samples of b (the nearest one in space)."""
    if level.ia is None:
        return cur
    if len(cur) == spec_a.n_vertices and len(level.ia) != spec_a.n_vertices:
        cur = cur[level.ia]
    pos = np.full(spec_b.n_vertices, -1, dtype=np.int64)
    pos[level.ib] = np.arange(len(level.ib))
    if (pos[cur] < 0).any():
        snap = nearest_neighbors(spec_b.vertices, spec_b.vertices[level.ib], "kdtree")
        cur = level.ib[snap[cur]]
    return cur


def refine(
    p2p,
    spec_a,
    spec_b,
    schedule,
    nn_method="auto",
    pairs=None,
    dense=True,
    guided=True,
    coarse=None,
    checkpoint=None,
    resume=None,
    masks=None,
    stop_after=None,
    anchors=None,
):
    """Run a refinement schedule from an initial point map.

    Parameters
    ----------
    p2p : (n_a,) int, initial map a -> b (vertex indices of b); unused with ``resume``.
    spec_a, spec_b : :class:`sfop.spectrum.Spectrum` with at least
        ``schedule.k_max`` eigenpairs (larger sizes are clipped).
    schedule : :class:`sfop.filters.Schedule`.
    pairs : optional (idx_a, idx_b) sample pairs (:class:`sfop.sampling.SamplePairs`).
        The iterations then run on
        the samples only (``C_pi`` by least squares on the sampled rows, nearest
        neighbours among the samples of b), and ``p2p`` may be given either
        dense (n_a,) or on the samples (len(idx_a),); the map returned is
        dense, from the last C, unless ``dense`` is False (then it is the map of
        the samples of a, as vertex indices of b). With samples, the dense map
        is searched near the samples' matches (``guided``, linear cost, see
        :func:`sfop.pointmap.guided_pointmap`) or among all of b.
    coarse : optional (idx_a, idx_b), fewer samples than ``pairs``: coarse to
        fine. Every step below the schedule's largest spectral size runs on
        these samples, the steps at that size at the resolution of ``pairs``;
        the map passes from one to the other through the guided search. Samples
        that resolve the largest size's eigenfunctions find the map; the last
        steps settle it on the finer resolution.
    checkpoint : optional :class:`Checkpoint`, filled in with the state before
        the first step at the largest size (left empty when no step comes before),
        or with ``stop_after`` where the refinement stopped.
    resume : optional filled :class:`Checkpoint` of a refinement with the same
        schedule on ``coarse`` (or on ``pairs`` when ``coarse`` is None): the
        steps it had run are skipped and the refinement goes on from its state.
    stop_after : optional number of the schedule's stages to run: the refinement
        stops after them and returns the map of the samples it ran on (as with
        ``dense`` False) and the last C; with ``checkpoint``, to go on later.
    masks : optional dict that keeps the SFOP masks of the steps for the next
        refinement with the same schedule between the same two spectra (a match
        runs a dozen; each mask evaluates the filter banks, ~0.5 ms); filled in here.
    anchors : optional :class:`sfop.landmarks.Landmarks` (working vertices): every
        point-map step keeps each landmark of a (among the samples, with ``pairs``)
        on its partner, and so does the map returned.

    Returns
    -------
    p2p : (n_a,) int, the refined map. C : the last functional map (k, k).
    """
    k_avail = min(spec_a.k, spec_b.k)
    Ea, Eb = spec_a.evecs, spec_b.evecs
    size_max = min(max((sz for _, sz in schedule.steps()), default=1), k_avail)
    fine = _level(spec_a, spec_b, pairs, size_max, anchors)
    lv, until = fine, 0
    if coarse is not None:
        until = size_max - 1
        lv = _level(spec_a, spec_b, coarse, until, anchors)
    if resume is not None:
        on = coarse if coarse is not None else pairs
        if on is None or any(not np.array_equal(r, c) for r, c in zip(resume.pairs, on, strict=True)):
            raise ValueError("resume: a checkpoint on other samples than coarse (or pairs)")
        cur, C = resume.cur, resume.C
    else:
        p2p = np.asarray(p2p, dtype=np.int64)
        if lv is not fine and len(p2p) != spec_a.n_vertices:
            # a map of the samples of a, as the coarse level needs a dense one: every vertex
            # takes the image of its nearest sample (the samples keep theirs)
            p2p = p2p[nearest_neighbors(spec_a.vertices, spec_a.vertices[fine.ia], "kdtree")]
        cur, C = _onto(p2p, lv, spec_a, spec_b), None

    def finer(cur, C):
        # from the coarse samples to the finer resolution (before any step: the initial
        # map): onto finer samples, the last C's map among them, searched in full (an 80K
        # pair, 5,000 samples: 0.3 s, against 1.6 s for a dense map searched near the
        # coarse samples' matches, then read on the samples); onto every vertex, that dense map
        if C is None:
            return _onto(p2p, fine, spec_a, spec_b)
        if fine.ia is not None:
            return fine.ib[fine.forward(C, nn_method)]
        return guided_pointmap(C, spec_a, spec_b, (lv.ia, lv.ib), cur)

    masks = {} if masks is None else masks
    fixed = None  # (stage, size) at which the map stopped changing
    back = None  # the reverse map b -> a, for bidirectional stages
    n_stop = None  # the steps of the first stop_after stages
    if stop_after is not None:
        n_stop = sum(len(st.sizes) * st.iterations for st in schedule.stages[:stop_after])

    def keep(step):  # the state now, before step ``step``
        checkpoint.cur, checkpoint.C, checkpoint.pairs, checkpoint.step = cur, C, (lv.ia, lv.ib), step

    for step, (stage, size) in enumerate(schedule.steps()):
        size = min(size, k_avail)
        if resume is not None and step < resume.step:
            continue
        if step == n_stop:
            break
        if checkpoint is not None and size >= size_max and checkpoint.C is None and C is not None:
            keep(step)
        if lv is not fine and size > until:
            cur, lv = finer(cur, C), fine
        key = (id(stage), size)
        if key == fixed:
            continue
        mkey = (id(stage), size, id(spec_a), id(spec_b))
        if mkey not in masks:
            idx = schedule.stages.index(stage)
            masks[mkey] = stage_mask(
                stage, spec_a.evals, spec_b.evals, size, where=f"{schedule.name}: stages[{idx}]"
            )
        if lv.ia is None and stage.params.get("bidirectional"):
            # average the map's functional map with the transpose of the reverse map's
            C_ab = fmap_from_pointmap(cur, Ea, spec_a.mass, Eb, size, size)
            if back is None:
                back = lv.backward(C_ab.T, nn_method)
            C_pi = 0.5 * (C_ab + fmap_from_pointmap(back, Eb, spec_b.mass, Ea, size, size).T)
            C = C_pi * masks[mkey]
            new = lv.forward(C, nn_method)
            back = lv.backward(C.T, nn_method)
        elif lv.ia is None:
            C_pi = fmap_from_pointmap(cur, Ea, spec_a.mass, Eb, size, size)
            C = C_pi * masks[mkey]
            new = lv.forward(C, nn_method)
        else:
            C_pi = np.linalg.solve(lv.Gs[:size, :size], lv.Es[:, :size].T @ Eb[cur, :size])
            C = C_pi * masks[mkey]
            new = lv.ib[lv.forward(C, nn_method)]
        new = lv.pinned(new)
        if np.array_equal(new, cur):
            fixed = key
        cur = new
    if n_stop is not None:
        if checkpoint is not None:
            keep(n_stop)
        return cur, C
    if lv is not fine:  # every size was coarse
        cur, lv = finer(cur, C), fine
    if lv.ia is not None and dense:
        if guided:
            cur = guided_pointmap(C, spec_a, spec_b, (lv.ia, lv.ib), cur)
        else:
            cur = pointmap_from_fmap(C, Ea, Eb, method=nn_method)
    if anchors is not None:
        cur = np.array(cur, dtype=np.int64)
        if len(cur) == spec_a.n_vertices and (lv.ia is None or dense):
            cur[anchors.a] = anchors.b
        else:
            cur = lv.pinned(cur)
    return cur, C
