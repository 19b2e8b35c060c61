"""Step 5: partial symmetric flips, found and undone; the stretch of a map.

A map between two near-symmetric shapes (people, animals) can be right on one
part and mirrored on another: the legs matched correctly, the upper body
left/right swapped. Refinement cannot undo it (both parts are locally
isometric) and the global orientation term of the initial map does not see it.
Locally it shows plainly: a mirrored part maps each triangle of a onto b with
its winding reversed.

:func:`orientation_field` measures that per vertex; :func:`flip_region` gives
the mirrored part; composing the map there with an intrinsic self-symmetry of
one of the two shapes (:func:`symmetry_map`) gives the unflipped candidate,
which :func:`correct_flips` refines and keeps only if its own field says it is
less mirrored and its map is smoother (:mod:`sfop.score`). :func:`map_stretch`, the
mean image length of a's edges, is a diagnostic: it depends on the two meshings.
"""

import dataclasses
import logging

import numpy as np

from . import cache
from .constants import (
    DEFAULT_SAMPLES,
    DEFAULT_WEIGHTS,
    FIELD_K,
    FLIP_CLEAN,
    FLIP_COVERAGE,
    FLIP_DIRICHLET,
    FLIP_KEEP,
    FLIP_PROBE_STOP,
    FLIP_ROUNDS,
    FLIP_SHARE,
    PROBE_SAMPLES,
    PROBE_SCHEDULE,
    SAMPLE_THRESHOLD,
    SYMMETRY_CANDIDATES,
)
from .geometry import edge_table, vertex_normals
from .init import point_map, rank_initial_maps
from .pointmap import guided_pointmap, nearest_neighbors
from .refine import Checkpoint, refine
from .score import MapScore, map_score

log = logging.getLogger("sfop")


def face_orientation(Va, Fa, Vb, Fb, p2p):
    """Per face of a (m_a,): +1 where the map keeps its winding on b, -1 where it
    reverses it, 0 where the image triangle is degenerate (two corners on one vertex).

    The image triangle ``(Vb[p2p[i]], Vb[p2p[j]], Vb[p2p[k]])`` is compared with
    b's vertex normals at its corners.
    """
    W = Vb[p2p[Fa]]  # (m_a, 3, 3)
    n = np.cross(W[:, 1] - W[:, 0], W[:, 2] - W[:, 0])
    ref = vertex_normals(Vb, Fb)[p2p[Fa]].sum(axis=1)
    return np.sign(np.einsum("ij,ij->i", n, ref))


def orientation_field(spec_a, spec_b, p2p, k=FIELD_K):
    """Smooth per-vertex orientation of a point map a -> b, (n_a,) in about [-1, 1].

    The face signs of :func:`face_orientation` averaged onto the vertices and
    low-passed on the first ``k`` eigenfunctions of a: positive where the map
    preserves orientation, negative on a mirrored part.
    """
    Fa = spec_a.faces
    s = face_orientation(spec_a.vertices, Fa, spec_b.vertices, spec_b.faces, np.asarray(p2p, dtype=np.int64))
    idx = Fa.T.ravel()  # the faces' corners 0, then 1, then 2
    total = np.bincount(idx, np.tile(s, 3), minlength=spec_a.n_vertices)
    count = np.bincount(idx, np.tile(np.abs(s), 3), minlength=spec_a.n_vertices)
    v = total / np.maximum(count, 1.0)
    E = spec_a.evecs[:, : min(k, spec_a.k)]
    return E @ (E.T @ (spec_a.mass * v))


def flip_region(field, mass):
    """(mask (n_a,) bool, area share) of the part where the field is negative."""
    R = field < 0
    return R, float(mass[R].sum() / mass.sum())


def map_stretch(spec_a, spec_b, p2p):
    """Mean length on b of the images of a's edges, over a's mean edge length.

    About 1 for a near-isometric map that is as smooth as the two triangulations
    allow (both shapes have unit area); a seam (a part of a sent to the far side
    of b, as a partial flip or a swapped limb does) raises it.
    """
    E = edge_table(spec_a.faces)[0]
    Va, Vb = spec_a.vertices, spec_b.vertices
    p2p = np.asarray(p2p, dtype=np.int64)
    image = np.linalg.norm(Vb[p2p[E[:, 0]]] - Vb[p2p[E[:, 1]]], axis=1).mean()
    edge = np.linalg.norm(Va[E[:, 0]] - Va[E[:, 1]], axis=1).mean()
    return float(image / edge)


def turn_map(spec):
    """(n,) each vertex of a turned half a turn about a's longest principal axis (area
    weighted, through its centroid), onto its nearest vertex.

    A body matched front to back (turned about its vertical axis) scores like the
    right map: the turn is nearly an isometry that keeps orientation, so neither the
    orientation term nor the map scores see it. The contest composes its best map
    with this turn of a and refines it as a probe (:func:`sfop.starts.turned`): when
    it scores as well, the match is doubted. The turn is extrinsic (rigid-motion
    equivariant); a shape with no such near-symmetry gives a poor probe, which scores badly.
    """
    V = spec.vertices
    c, axis = long_axis(spec)
    R = 2 * np.outer(axis, axis) - np.eye(3)
    return nearest_neighbors((V - c) @ R.T + c, V, "kdtree")


def shape_turn(shape):
    """:func:`turn_map` of a :class:`sfop.Shape`'s spectrum, memoised on the shape
    (``shape.turn``): the contest's probe and part recombination's turned donors
    share it, as do the pairs of a collection with the same source."""
    if shape.turn is None:
        shape.turn = turn_map(shape.spectrum)
    return shape.turn


def long_axis(spec):
    """(centroid (3,), unit axis (3,)): a's area-weighted centroid (its area is 1) and
    longest principal axis."""
    V, m = spec.vertices, spec.mass
    c = m @ V
    return c, np.linalg.svd(np.sqrt(m)[:, None] * (V - c), full_matrices=False)[2][0]


SYMMETRY_ENTRY = "-symmetry"  # a cached shape's self-symmetry: its own entry, beside the shape's


def _symmetry_settings():
    """What a self-symmetry depends on besides the shape: a cached one is used only
    when it was computed with the same."""
    return repr(
        (
            SYMMETRY_CANDIDATES,
            PROBE_SAMPLES,
            PROBE_SCHEDULE,
            DEFAULT_WEIGHTS,
            SAMPLE_THRESHOLD,
            DEFAULT_SAMPLES,
        )
    )


def _cached_symmetry(shape):
    """The self-symmetry stored beside the shape's cache entry, or None."""
    folder, key = shape.cache_entry

    def build(z):
        q = z["symmetry"]
        if str(z["settings"]) != _symmetry_settings():
            return None  # computed with other settings: computed again (and replaced)
        n = shape.spectrum.n_vertices
        if q.shape != (n,) or not np.issubdtype(q.dtype, np.integer) or not 0 <= q.min() <= q.max() < n:
            raise ValueError("not a map of this shape's vertices")
        return q.astype(np.int64)

    return cache.load(folder, key + SYMMETRY_ENTRY, build)


def symmetry_map(shape, nn_method="auto"):
    """Intrinsic self-symmetry of a shape (n,) (left/right for a body), memoised on it.

    The best orientation-reversing self map of :func:`sfop.init.rank_initial_maps`
    among :data:`sfop.constants.SYMMETRY_CANDIDATES`. On a shape with no such
    symmetry it is just the least bad reversing map; callers must check what
    they gain from it. A shape from a cache (``shape.cache_entry``) keeps its
    symmetry in an entry of its own (key + ``"-symmetry"``) when first computed,
    and reads it from there later (a FAUST_r shape: 0.5 s computed).
    """
    if shape.symmetry is None and shape.cache_entry is not None:
        shape.symmetry = _cached_symmetry(shape)
    if shape.symmetry is None:
        best = rank_initial_maps(shape, shape, SYMMETRY_CANDIDATES, nn_method=nn_method, reversing=True)[0]
        if shape.spectrum.n_vertices > SAMPLE_THRESHOLD:
            # the map of the samples, each vertex taking its nearest sample's image: it
            # only starts refinements, which work on samples at this size (an 80K body:
            # 0.3 s, against 1.6 s for a dense map searched near the samples' images)
            s = shape.fps(DEFAULT_SAMPLES)
            on_samples = point_map(best.C, shape, shape, targets=(s, s), nn_method=nn_method)
            V = shape.spectrum.vertices
            shape.symmetry = on_samples[nearest_neighbors(V, V[s], "kdtree")]
        else:
            shape.symmetry = point_map(best.C, shape, shape, nn_method=nn_method)
        if shape.cache_entry is not None:
            folder, key = shape.cache_entry
            try:
                cache.store(
                    folder,
                    key + SYMMETRY_ENTRY,
                    {"symmetry": shape.symmetry, "settings": _symmetry_settings()},
                )
            except OSError as exc:
                log.warning("%s: cannot write cache entry in %s (%s)", shape.name, folder, exc.strerror)
    return shape.symmetry


@dataclasses.dataclass
class FlipTrial:
    """One tried correction: the side whose symmetry was used, and what it gave.

    mirrored_share : share of a's area the refined candidate still mirrors.
    score : its :class:`sfop.score.MapScore`. p2p : (n_a,) the refined candidate as
        measured (refined on samples: the samples' map, each vertex taking its
        nearest sample's image; :attr:`FlipCorrection.p2p` is then searched densely).
    stopped : the candidate lost on samples and was not refined in full (its
        ``score`` is then the sampled one's, ``mirrored_share`` nan, ``p2p`` None).
    ratio : its Dirichlet ratio over the input's (both sampled when ``stopped``).
    """

    side: str
    mirrored_share: float
    score: MapScore
    p2p: np.ndarray = None
    stopped: bool = False
    ratio: float = float("nan")

    def removes_seam(self, base):
        """True when this candidate's map is smoother than the input's (``base``, a
        :class:`sfop.score.MapScore`) by :data:`sfop.constants.FLIP_DIRICHLET` and
        covers b no worse, up to :data:`sfop.constants.FLIP_COVERAGE`."""
        return (
            self.score.dirichlet <= FLIP_DIRICHLET * base.dirichlet
            and self.score.coverage <= base.coverage + FLIP_COVERAGE
        )


@dataclasses.dataclass
class FlipCorrection:
    """What :func:`correct_flips` measured and did.

    mirrored_share : share of a's area the input map mirrors.
    score : the input map's :class:`sfop.score.MapScore`, measured as the trials are
        (None when nothing was tried).
    corrected_with : "a", "b" (whose self-symmetry undid the flip) or "none".
    trials : the corrections tried, in order.
    p2p : (n_a,) the map kept. C : its functional map, or None when it is the input.
    """

    mirrored_share: float
    score: MapScore = None
    corrected_with: str = "none"
    trials: list = dataclasses.field(default_factory=list)
    p2p: np.ndarray = None
    C: np.ndarray = None


def correct_flips(
    shape_a,
    shape_b,
    p2p,
    schedule,
    nn_method="auto",
    pairs=None,
    share=FLIP_SHARE,
    coarse=None,
    trial_pairs=None,
    masks=None,
):
    """Undo a partial left/right flip of a refined map (working-mesh indices).

    Where the :func:`orientation_field` of ``p2p`` is negative on more than
    ``share`` of a's area, two candidates replace the map there: composed with
    b's self-symmetry after it, or with a's before it. Each is refined with
    ``schedule`` and measured again; first on
    :data:`sfop.constants.PROBE_SAMPLES` farthest-point samples, where a candidate
    whose Dirichlet ratio rises above :data:`sfop.constants.FLIP_PROBE_STOP` times
    the input's (refined the same way) stops: a correction that opens a seam
    costs a tenth of a refinement. The least
    mirrored candidate replaces the
    map if it is mirrored on at most :data:`sfop.constants.FLIP_KEEP` of the
    area the input was, and if it :meth:`FlipTrial.removes_seam`. The last test
    tells a real flip from a part that is only mirrored within itself (a foot or
    a hand reversed in place, a small error): undoing a flip removes the seam
    where the map jumped from one side to the other, which lowers the Dirichlet
    energy of the map (:mod:`sfop.score`); "correcting" a part mirrored in place
    sends it to the other side and opens such a seam.

    With ``pairs`` (the refinement's, ``coarse`` its coarse part) the candidates
    are refined on them and measured, like the input, as the samples' maps with
    every vertex taking its nearest sample's image; the one kept is then searched
    densely (:func:`sfop.pointmap.guided_pointmap`).

    With ``trial_pairs`` (fewer samples than the refinement's resolution, e.g.
    the contest's) every candidate is refined with the whole schedule on them and
    measured there (the input too), as above; only the kept one is refined at the
    refinement's resolution, going on from its state before the schedule's largest
    size when ``trial_pairs`` are ``coarse`` (a rejected candidate costs a
    refinement on the samples instead of one to the vertex).

    ``masks``: as in :func:`sfop.refine.refine`, shared by every refinement here.

    Returns a :class:`FlipCorrection`.
    """
    spec_a, spec_b = shape_a.spectrum, shape_b.spectrum
    masks = {} if masks is None else masks
    R, base = flip_region(orientation_field(spec_a, spec_b, p2p), spec_a.mass)
    out = FlipCorrection(mirrored_share=base, p2p=p2p)
    if base <= share:
        return out
    best_share = FLIP_KEEP * base
    # with samples the candidates refined in full stay maps of the samples, measured with
    # every vertex taking its nearest sample's image, and so is the input: only a kept
    # candidate is searched densely (an 80K pair: 1.4 s per candidate)
    measure = pairs if trial_pairs is None else trial_pairs
    cell = (
        None if measure is None else nearest_neighbors(spec_a.vertices, spec_a.vertices[measure[0]], "kdtree")
    )
    out.score = map_score(spec_a, spec_b, p2p if cell is None else p2p[measure[0]][cell])
    # each candidate is refined first on a few samples (a tenth of the cost), where a
    # candidate that opens a clear seam stops. Samples can only say "worse": a sampled
    # refinement may leave a flip that the dense one undoes (FAUST_r 088 -> 094: 1.00
    # on samples, 0.77 dense), so only a large rise stops a candidate
    few = (shape_a.fps(PROBE_SAMPLES), shape_b.fps(PROBE_SAMPLES))
    # scored as the map of the samples, each vertex taking its nearest sample's image:
    # no dense search (an 80K pair: 2 s each), and a score of the samples' map alone
    cells = nearest_neighbors(spec_a.vertices, spec_a.vertices[few[0]], "kdtree")

    def probe_score(q):
        q = refine(q, spec_a, spec_b, schedule, nn_method=nn_method, pairs=few, dense=False, masks=masks)[0]
        return map_score(spec_a, spec_b, q[cells])

    probe_base = probe_score(p2p)
    kept = None  # the best candidate so far: (its start, its refined map and C, its checkpoint)
    for side in ("b", "a"):
        q = p2p.copy()
        if side == "b":
            q[R] = symmetry_map(shape_b, nn_method)[p2p[R]]
        else:
            q[R] = p2p[symmetry_map(shape_a, nn_method)[R]]
        probe = probe_score(q)
        if probe.dirichlet > FLIP_PROBE_STOP * probe_base.dirichlet:
            ratio = probe.dirichlet / probe_base.dirichlet
            out.trials.append(FlipTrial(side, float("nan"), probe, None, stopped=True, ratio=ratio))
            continue
        start, keep = q, None
        if trial_pairs is None:
            q_run, C = refine(
                q,
                spec_a,
                spec_b,
                schedule,
                nn_method=nn_method,
                pairs=pairs,
                coarse=coarse,
                dense=pairs is None,
                masks=masks,
            )
        else:
            # trials on the coarse part of the refinement go on from there if kept
            keep = Checkpoint() if _same_samples(trial_pairs, coarse) else None
            q_run, C = refine(
                q,
                spec_a,
                spec_b,
                schedule,
                nn_method=nn_method,
                pairs=trial_pairs,
                dense=False,
                checkpoint=keep,
                masks=masks,
            )
        q = q_run if cell is None else q_run[cell]
        _, s = flip_region(orientation_field(spec_a, spec_b, q), spec_a.mass)
        score = map_score(spec_a, spec_b, q)
        trial = FlipTrial(side, s, score, q, ratio=score.dirichlet / out.score.dirichlet)
        out.trials.append(trial)
        if s <= best_share and trial.removes_seam(out.score):
            best_share, out.corrected_with, kept = s, side, (start, q_run, C, keep)
        if out.corrected_with == side and s <= FLIP_CLEAN * share:
            break  # clean enough: the other side's symmetry is not needed
    if kept is not None:
        # only the candidate kept in the end is taken to the refinement's resolution (the
        # choice between the two sides rests on the trials alone)
        start, q_run, out.C, keep = kept
        if trial_pairs is not None:
            resume = keep if keep is not None and keep.C is not None else None
            q_run, out.C = refine(
                start,
                spec_a,
                spec_b,
                schedule,
                nn_method=nn_method,
                pairs=pairs,
                coarse=coarse,
                dense=pairs is None,
                resume=resume,
                masks=masks,
            )
        out.p2p = q_run if pairs is None else guided_pointmap(out.C, spec_a, spec_b, pairs, q_run)
    if out.corrected_with == "none":
        log.info(
            "mirrored part on %.1f%% of the source's area; no symmetric correction "
            "helps (mirrored %s, Dirichlet ratio %s of the input's)",
            100 * base,
            "/".join(
                "stopped on samples" if t.stopped else f"{100 * t.mirrored_share:.1f}%" for t in out.trials
            ),
            "/".join(f"{t.ratio:.3f}" for t in out.trials),
        )
    else:
        log.info(
            "mirrored part on %.1f%% of the source's area; corrected with the symmetry of %s: %.1f%% left",
            100 * base,
            out.corrected_with,
            100 * best_share,
        )
    return out


def _same_samples(s, t):
    """Two (idx_a, idx_b) sample pairs (or None) are the same samples."""
    if s is None or t is None:
        return s is t
    return all(np.array_equal(x, y) for x, y in zip(s, t, strict=True))


def unflip(
    shape_a,
    shape_b,
    p2p,
    C,
    schedule,
    nn_method="auto",
    pairs=None,
    coarse=None,
    trial_pairs=None,
    masks=None,
):
    """Up to :data:`sfop.constants.FLIP_ROUNDS` :func:`correct_flips` in a row: (p2p, C)."""
    for _ in range(FLIP_ROUNDS):
        fix = correct_flips(
            shape_a,
            shape_b,
            p2p,
            schedule,
            nn_method=nn_method,
            pairs=pairs,
            coarse=coarse,
            trial_pairs=trial_pairs,
            masks=masks,
        )
        if fix.C is None:
            break
        p2p, C = fix.p2p, fix.C
    return p2p, C
