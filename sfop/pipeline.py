"""The whole data flow in one call: :func:`match`, and the contest between hypotheses.

mesh -> spectrum (:mod:`sfop.shape`) -> candidate initial maps (:mod:`sfop.init`)
-> filter-bank refinement (:mod:`sfop.refine`) -> partial-flip correction
(:mod:`sfop.symmetry`) -> the best hypothesis -> dense point map.
"""

import dataclasses
import logging
import time

import numpy as np

from .constants import (
    CONTEST_SAMPLES,
    DEFAULT_K,
    DEFAULT_SAMPLES,
    SAME_SHARE,
    SAMPLE_THRESHOLD,
    SUSPECT_COVERAGE,
    SUSPECT_DIRICHLET,
    UNSURE_APART,
    UNSURE_MARGIN,
    UNSURE_SHARE,
)
from .errors import InputError
from .filters import get_schedule
from .init import InitSettings, fmap_operators, initial_fmap, orientation_ratio, point_map, rank_initial_maps
from .parallel import jobs_count
from .pointmap import nearest_neighbors
from .refine import Checkpoint, refine
from .score import MapScore, map_score
from .shape import Shape, load_surface, prepare_timed
from .spectrum import check_laplacian
from .symmetry import flip_region, map_stretch, orientation_field, unflip

log = logging.getLogger("sfop")


@dataclasses.dataclass
class Timings:
    """Seconds spent in each stage of :func:`match` (``write`` is filled by the CLI)."""

    read: float = 0.0
    spectrum_a: float = 0.0
    spectrum_b: float = 0.0
    sampling: float = 0.0
    init: float = 0.0
    refine: float = 0.0
    unflip: float = 0.0
    write: float = 0.0
    total: float = 0.0

    def items(self):
        """(stage, seconds) pairs, in stage order."""
        return [(f.name, getattr(self, f.name)) for f in dataclasses.fields(self)]


@dataclasses.dataclass
class MatchResult:
    """Output of :func:`match`.

    p2p : (n_a,) int64, the vertex of b matched to each vertex of a.
    fmap : (k, k) the final functional map (coefficients on b -> on a).
    fmap_init : (k0, k0) the initial functional map (None when p2p_init was given;
        the transpose of b -> a's when the winning hypothesis came from that direction).
    timings : :class:`Timings`.
    p2p_init : (n_a,) int64, the point map the refinement of the winning hypothesis
        started from (input vertices), to refine the same start with another
        schedule (``match(..., p2p_init=result.p2p_init)``); None when the
        refinement ran on samples (its start is then a map of the samples only).
    hypotheses : the :class:`Hypothesis` list of the contest, in the order refined
        (empty when no contest ran); see :func:`match` (``contest_samples``) for
        which of them were refined at full resolution.
    chosen : index of the returned map's hypothesis in ``hypotheses`` (None: no contest).
    unsure : why the map may be wrong, one sentence each with the scores (empty when
        nothing is suspicious; see :func:`doubts`). Also logged as warnings.
    merged : the :class:`Merged` candidates of the contest: those that had become the
        same map as an earlier hypothesis after the schedule's first stage.
    """

    p2p: np.ndarray
    fmap: np.ndarray
    fmap_init: np.ndarray
    timings: Timings
    p2p_init: np.ndarray = None
    hypotheses: list = dataclasses.field(default_factory=list)
    unsure: list = dataclasses.field(default_factory=list)
    chosen: int = None
    merged: list = dataclasses.field(default_factory=list)

    @property
    def winner(self):
        """The :class:`Hypothesis` whose map was returned (None when no contest ran)."""
        return None if self.chosen is None else self.hypotheses[self.chosen]

    def report(self):
        """A JSON-ready dict: ``unsure``, the ``hypotheses`` with their scores (the
        returned one marked ``chosen``), the ``merged`` candidates and the ``timings``
        in seconds."""
        best = self.winner
        return {
            "unsure": list(self.unsure),
            "hypotheses": [
                {
                    "direction": h.direction,
                    "k0": h.k0,
                    "orientation": h.orientation,
                    "flipped": bool(h.flipped),
                    "mirrored": round(h.mirrored, 4),
                    "dirichlet": round(h.quality.dirichlet, 4),
                    "coverage": round(h.quality.coverage, 4),
                    "samples": h.samples,
                    "chosen": h is best,
                }
                for h in self.hypotheses
            ],  # fmt: skip
            "merged": [dataclasses.asdict(m) for m in self.merged],
            "timings": {name: round(sec, 3) for name, sec in self.timings.items()},
        }


@dataclasses.dataclass
class Hypothesis:
    """One fully refined candidate of the contest, and its scores.

    direction : "a->b", or "b->a" (a b -> a candidate started a -> b from its
        transposed functional map). k0, orientation : the candidate's settings.
    flipped : the final map reverses orientation: its functional map does
        (:func:`sfop.init.orientation_ratio` > 1/2) and so does the point map on more
        than half of a's area (``mirrored``, :func:`sfop.symmetry.orientation_field`).
    quality : :class:`sfop.score.MapScore` of the final map (its ``value``: lower is better).
    stretch : :func:`sfop.symmetry.map_stretch` of the final map: the tie-breaker of
        :func:`pick_winner` between hypotheses whose values are within the margin.
    p2p, C : the final map (working mesh of a) and its functional map.
    C0 : the initial functional map (a -> b convention). start : the point map the
        refinement started from (dense, or on the samples it was refined on).
    C_start : the functional map ``start`` was read from (a -> b convention).
    samples : the samples per shape it was refined on (0: the match's full resolution).
    mirrored : share of a's area on which the final map reverses orientation.
    checkpoint : on the contest's samples of a coarse-to-fine run, the
        :class:`sfop.refine.Checkpoint` its refinement at the run's resolution resumes from.
    warm : there, its refinement's :class:`sfop.refine.Checkpoint` after the schedule's
        first stage (what :func:`_contest` compares candidates by).
    """

    direction: str
    k0: int
    orientation: float
    flipped: bool
    quality: MapScore
    stretch: float
    p2p: np.ndarray
    C: np.ndarray
    C0: np.ndarray
    start: np.ndarray
    C_start: np.ndarray = None
    samples: int = 0
    mirrored: float = 0.0
    checkpoint: object = None
    warm: object = None

    @property
    def score(self):
        """Sort key of the contest: orientation kept first, then the lowest :attr:`quality` value."""
        return (self.flipped, self.quality.value)

    @property
    def suspect(self):
        """Flipped, torn or not covering b: worth matching in the other direction too."""
        q = self.quality
        return self.flipped or q.dirichlet > SUSPECT_DIRICHLET or q.coverage > SUSPECT_COVERAGE


@dataclasses.dataclass
class Merged:
    """A candidate of the contest not refined beyond the schedule's first stage: its map
    was then the same as hypothesis ``same_as``'s (an index in ``MatchResult.hypotheses``)."""

    direction: str
    k0: int
    orientation: float
    same_as: int


@dataclasses.dataclass(frozen=True)
class MatchOptions:
    """The options of :func:`match` that change the map, as one value.

    What ``sfop match`` and ``sfop batch`` share, so that a collection is
    matched with the settings tuned on a pair: ``match(a, b, **options.kwargs())``.
    """

    filters: object = "default"
    k: int = None
    samples: object = "auto"
    contest_samples: object = "auto"
    laplacian: str = "auto"
    unflip: bool = True
    init: dict = None

    def kwargs(self):
        """The options as keyword arguments of :func:`match`."""
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}


def spectral_sizes(schedule, settings):
    """``(k_default, k_min)``: the eigenpairs a match with this schedule and these
    :class:`sfop.init.InitSettings` asks of each shape, and the fewest it can use."""
    k0 = max([settings.k] + [c.k for c in settings.candidates])
    return max(schedule.k_max, k0, DEFAULT_K), k0


@dataclasses.dataclass
class _Run:
    """What every refinement of one :func:`match` call shares."""

    schedule: object
    nn_method: str
    unflip: bool
    subset: tuple
    timings: Timings
    contest: tuple = None  # the samples the contest refines on (None: as subset)
    coarse: tuple = None  # refinements at the run's resolution run their steps below the
    #                       largest size on these samples (None: no coarse part; see refine)
    masks: dict = dataclasses.field(default_factory=dict)  # the steps' SFOP masks (see refine)
    merged: list = dataclasses.field(default_factory=list)  # the contest's Merged candidates


def _refine_map(sa, sb, p2p, run, samples, flips=True, checkpoint=None, resume=None):
    """Refinement with the run's schedule on ``samples`` (None: every vertex), then,
    with ``flips``, the partial-flip correction: (dense p2p, C). ``checkpoint``,
    ``resume``: as in :func:`sfop.refine.refine`."""
    t = time.perf_counter()
    coarse = run.coarse if samples is run.subset else None
    p2p, C = refine(p2p, sa.spectrum, sb.spectrum, run.schedule, nn_method=run.nn_method,
                    samples=samples, coarse=coarse, checkpoint=checkpoint, resume=resume,
                    masks=run.masks)  # fmt: skip
    run.timings.refine += time.perf_counter() - t
    if run.unflip and flips:
        t = time.perf_counter()
        # at every vertex, the flip candidates are refined and measured on the contest's
        # samples; only the kept one at every vertex
        trials = run.contest if samples is None else None
        p2p, C = unflip(sa, sb, p2p, C, run.schedule, nn_method=run.nn_method, samples=samples,
                        coarse=coarse, trial_samples=trials, masks=run.masks)  # fmt: skip
        run.timings.unflip += time.perf_counter() - t
    return p2p, C


def _contest(sa, sb, init, run):
    """Refine the best-ranked initial maps of one or both directions; return the hypotheses.

    The ``init.refined`` best candidates of :func:`sfop.init.rank_initial_maps`
    for a -> b and, depending on ``init.directions``, for b -> a (each turned
    into a map a -> b through its transposed functional map) are each fully
    refined a -> b. "both" always matches in the two directions, "forward" never
    in the reverse one, "auto" (default) only when the best a -> b map is
    :attr:`Hypothesis.suspect`. The winner (:attr:`Hypothesis.score`) preserves
    orientation and, among those, has the best :class:`sfop.score.MapScore`: a map
    that sends a part of a to the wrong place tears it from its neighbours (more
    Dirichlet energy), and one that folds a onto part of b leaves the rest of b
    uncovered.

    On the samples of a coarse-to-fine run, each candidate runs the schedule's first
    stage first; one whose map is then the same as an earlier hypothesis's
    (:func:`_same_map_test`) stops there and is recorded in ``run.merged``: the
    contest would refine one map twice and its scores could not tell the two apart.
    """
    timings = run.timings
    Qa, Qb = _orientation_operators(sa, sb, init)
    hypotheses = []
    same_map = _same_map_test(sa, sb, run)
    for reverse, (X, Y) in enumerate([(sa, sb), (sb, sa)]):
        if reverse:
            best = pick_winner(hypotheses)
            if init.directions == "forward" or (init.directions == "auto" and not best.suspect):
                break
        t = time.perf_counter()
        ranked = rank_initial_maps(X, Y, init.candidates, init.descriptor_step, init.weights,
                                   nn_method=run.nn_method)  # fmt: skip
        timings.init += time.perf_counter() - t
        for r in ranked[: init.refined]:
            # a b -> a hypothesis starts a -> b from its transposed functional map
            # (for a near-isometry, the inverse map's)
            t = time.perf_counter()
            C_start = r.C.T if reverse else r.C
            start = point_map(C_start, sa, sb, run.contest, run.nn_method)
            timings.init += time.perf_counter() - t
            fields = {"direction": "b->a" if reverse else "a->b", "k0": r.k0, "orientation": r.orientation}
            warm = None
            if same_map is not None:
                # the schedule's first stage, then on only for a map not yet in the contest
                t, warm = time.perf_counter(), Checkpoint()
                refine(start, sa.spectrum, sb.spectrum, run.schedule, nn_method=run.nn_method,
                       samples=run.contest, checkpoint=warm, masks=run.masks, stop_after=1)  # fmt: skip
                timings.refine += time.perf_counter() - t
                twin = next((i for i, g in enumerate(hypotheses) if same_map(g.warm.cur, warm.cur)), None)
                if twin is not None:
                    run.merged.append(Merged(**fields, same_as=twin))
                    log.info("candidate %s k0=%d orientation=%g: the same map as hypothesis %d after "
                             "the first stage", fields["direction"], r.k0, r.orientation, twin)  # fmt: skip
                    continue
            h = _hypothesis(sa, sb, start, run, run.contest, Qa, Qb, resume=warm, warm=warm,
                            C0=r.C0.T if reverse else r.C0, C_start=C_start, **fields)  # fmt: skip
            hypotheses.append(h)
    return hypotheses


def _same_map_test(sa, sb, run):
    """For a contest on fewer samples than the run's resolution, with a schedule whose
    first stage stays below its largest size (the part coarse to fine runs on those
    samples): a test of whether two maps of the contest's samples of a are the same
    map, apart (:data:`sfop.constants.UNSURE_APART`) on at most
    :data:`sfop.constants.SAME_SHARE` of a's area (each sample standing for the area
    nearest to it); else None."""
    stages, k = run.schedule.stages, min(sa.spectrum.k, sb.spectrum.k)
    if run.coarse is None or len(stages) < 2:
        return None
    if max(min(sz, k) for sz in stages[0].sizes) >= min(run.schedule.k_max, k):
        return None
    Va, Vb = sa.spectrum.vertices, sb.spectrum.vertices
    cells = nearest_neighbors(Va, Va[run.contest[0]], "kdtree")
    area = np.bincount(cells, weights=sa.spectrum.mass, minlength=len(run.contest[0]))

    def same(p, q):
        return _apart(p, q, area, Vb) <= SAME_SHARE

    return same


def _orientation_operators(sa, sb, init):
    """(Qa, Qb): the orientation operators that tell a flipped hypothesis (memoised per shape)."""
    kq = min(max(c.k for c in init.candidates), sa.spectrum.k, sb.spectrum.k)
    return fmap_operators(sa, kq, init.descriptor_step).Q, fmap_operators(sb, kq, init.descriptor_step).Q


def _hypothesis(sa, sb, start, run, samples, Qa, Qb, resume=None, **fields):
    """Refine ``start`` on ``samples`` (:func:`_refine_map`) and score it: a :class:`Hypothesis`.

    Partial flips are corrected at the run's resolution only (on the contest's
    samples a correction that would take densely often does not). On the samples
    of a coarse-to-fine run, the refinement's :class:`sfop.refine.Checkpoint` is
    kept; ``resume``: one to go on from (at the run's resolution, or on the contest's
    samples after the first stage).
    """
    keep = Checkpoint() if run.coarse is not None and samples is run.coarse else None
    p2p, C = _refine_map(sa, sb, start, run, samples, flips=samples is run.subset,
                         checkpoint=keep, resume=resume)  # fmt: skip
    # reversed by its functional map and on most of a's area: a map right but for a
    # mirrored hand or head can reverse the low frequencies of C (FAUST_r 087 -> 094)
    mirrored = flip_region(orientation_field(sa.spectrum, sb.spectrum, p2p), sa.spectrum.mass)[1]
    h = Hypothesis(flipped=orientation_ratio(C, Qa, Qb) > 0.5 and mirrored > 0.5, mirrored=mirrored,
                   quality=map_score(sa.spectrum, sb.spectrum, p2p),
                   stretch=map_stretch(sa.spectrum, sb.spectrum, p2p), p2p=p2p, C=C, start=start,
                   samples=0 if samples is None else len(samples[0]),
                   checkpoint=keep if keep is not None and keep.C is not None else None,
                   **fields)  # fmt: skip
    log.info("hypothesis %s k0=%d orientation=%g%s: %s, Dirichlet ratio %.3f, coverage defect "
             "%.3f", h.direction, h.k0, h.orientation,
             f" on {h.samples} samples" if h.samples and samples is not run.subset else "",
             "flipped" if h.flipped else "orientation kept", h.quality.dirichlet,
             h.quality.coverage)  # fmt: skip
    return h


def _settle(sa, sb, hypotheses, run, init):
    """After a contest on samples: refine its hypotheses again at the run's resolution,
    the contest's winner and the rivals within :data:`sfop.constants.UNSURE_MARGIN`
    of it that are other maps (:func:`apart_share` above
    :data:`sfop.constants.UNSURE_SHARE`) first, then the others best first, until the
    best of those refined again is not :attr:`Hypothesis.suspect`. Returns the list
    with those replaced and the index of the winner among them (:func:`pick_winner`)."""
    Qa, Qb = _orientation_operators(sa, sb, init)
    out, done = list(hypotheses), []
    # the contest's winner and its rivals within the margin that are other maps
    # first: the tie between them is broken at full resolution
    first = pick_winner(hypotheses)
    i_first = next(i for i, h in enumerate(hypotheses) if h is first)
    close = [i for i, h in enumerate(hypotheses) if i != i_first and h.flipped == first.flipped
             and h.quality.value <= first.quality.value + UNSURE_MARGIN
             and apart_share(h, first, sa.spectrum, sb.spectrum) > UNSURE_SHARE]  # fmt: skip
    rest = sorted((i for i in range(len(hypotheses)) if i != i_first and i not in close),
                  key=lambda i: hypotheses[i].score)  # fmt: skip
    order = [i_first] + close + rest
    _refine_again(sa, sb, out, done, order, len(close), run, Qa, Qb)
    best = pick_winner([out[j] for j in done])
    if best.suspect and run.coarse is not None:
        # coarse to fine is trusted with maps that look right; a torn or flipped best
        # is refined again at full resolution throughout (FAUST_r 080 -> 094: 16.1
        # coarse to fine, 1.70 dense, from the same start)
        _refine_again(sa, sb, out, done, order, len(close), dataclasses.replace(run, coarse=None), Qa, Qb)
        best = pick_winner([out[j] for j in done])
    return out, next(j for j in done if out[j] is best)


def _refine_again(sa, sb, out, done, order, n_first, run, Qa, Qb):
    """Refine ``out[i]`` again at the run's resolution for i in ``order`` (the first
    ``n_first + 1`` in any case), until the best of ``done`` is not suspect; ``out``
    and ``done`` (indices refined again) are updated in place."""
    for n, i in enumerate(order):
        h = out[i]
        if i in done:  # refined again before (coarse to fine): the same start at this resolution
            start = h.start
        else:
            t = time.perf_counter()
            start = point_map(h.C_start, sa, sb, run.subset, run.nn_method)
            run.timings.init += time.perf_counter() - t
        fields = {f: getattr(h, f) for f in ("direction", "k0", "orientation", "C0", "C_start", "warm")}
        # coarse to fine goes on from the contest's refinement on the same samples
        # (its steps below the largest size are those of the coarse part)
        resume = h.checkpoint if run.coarse is not None else None
        out[i] = _hypothesis(sa, sb, start, run, run.subset, Qa, Qb, resume=resume, **fields)
        if i not in done:
            done.append(i)
        if n >= n_first and not pick_winner([out[j] for j in done]).suspect:
            return


def _contest_count(contest_samples, sizes):
    """Samples per shape for the contest, or 0 (refine every hypothesis at the run's
    resolution). ``sizes``: the vertex (or sample) counts of the run. "auto":
    :data:`sfop.constants.CONTEST_SAMPLES` where that cuts the nearest-neighbour
    work (the product of the counts) by half or more."""
    if isinstance(contest_samples, str) and contest_samples == "auto":
        n = CONTEST_SAMPLES
        return n if sizes[0] * sizes[1] >= 2 * n * n and min(sizes) > n else 0
    n = _samples_count(contest_samples, 0, 0, name="contest_samples")
    return n if n and min(sizes) > n else 0


def pick_winner(hypotheses):
    """The winning :class:`Hypothesis`: the best :attr:`Hypothesis.score`, except that
    among the hypotheses of the same orientation whose values are within
    :data:`sfop.constants.UNSURE_MARGIN` of the best, where the scores cannot tell
    them apart, the one with the shortest image edges (``stretch``) wins.

    The stretch depends on the two meshings, but all hypotheses of a pair share
    them; a collapsed map never ties (its coverage defect is far above).
    """
    best = min(hypotheses, key=lambda h: h.score)  # the first of equal scores
    close = [h for h in hypotheses if h.flipped == best.flipped
             and h.quality.value <= best.quality.value + UNSURE_MARGIN]  # fmt: skip
    return min(close, key=lambda h: h.stretch)


def apart_share(h, g, spec_a, spec_b):
    """Share of a's area that hypotheses h and g send more than
    :data:`sfop.constants.UNSURE_APART` apart on b (b has unit area)."""
    return _apart(h.p2p, g.p2p, spec_a.mass, spec_b.vertices)


def _apart(p, q, area, Vb):
    """The area (``area``: per entry of the maps p and q) that p and q send more than
    :data:`sfop.constants.UNSURE_APART` apart on b (vertices ``Vb``)."""
    return float(area[np.linalg.norm(Vb[p] - Vb[q], axis=1) > UNSURE_APART].sum())


def doubts(hypotheses, spec_a, spec_b, best=None):
    """Why the winner of a contest may be wrong: a list of sentences (empty when none).

    - every hypothesis reverses orientation;
    - the winner is :attr:`Hypothesis.suspect` (torn, or not covering b);
    - another orientation-preserving hypothesis scores within
      :data:`sfop.constants.UNSURE_MARGIN` of it and sends more than
      :data:`sfop.constants.UNSURE_SHARE` of a's area more than
      :data:`sfop.constants.UNSURE_APART` away from where the winner does
      (b has unit area): two different maps that the scores cannot tell apart.

    ``best``: the winner, when not :func:`pick_winner`'s.
    """
    if not hypotheses:
        return []
    best = best or pick_winner(hypotheses)
    ranked = [best] + [h for h in sorted(hypotheses, key=lambda h: h.score) if h is not best]
    q = best.quality
    out = []
    if best.flipped:
        out.append("every hypothesis reverses orientation (a mirrored map?)")
    elif best.suspect:
        out.append(f"the best map looks torn or folded: Dirichlet ratio {q.dirichlet:.3f} "
                   f"(limit {SUSPECT_DIRICHLET}), coverage defect {q.coverage:.3f} "
                   f"(limit {SUSPECT_COVERAGE})")  # fmt: skip
    for h in ranked[1:]:
        if h.flipped or abs(h.quality.value - q.value) > UNSURE_MARGIN:
            continue
        apart = apart_share(h, best, spec_a, spec_b)
        if apart > UNSURE_SHARE:
            out.append(f"two different maps score alike: {h.direction} k0={h.k0} scores "
                       f"{h.quality.value:.3f} against the winner's {q.value:.3f} and differs from "
                       f"it on {100 * apart:.0f}% of the source's area")  # fmt: skip
            break
    return out


def _samples_count(samples, n_a, n_b, name="samples"):
    if isinstance(samples, str) and samples == "auto":
        return DEFAULT_SAMPLES if max(n_a, n_b) > SAMPLE_THRESHOLD else 0
    if not isinstance(samples, (int, np.integer)) or isinstance(samples, bool) or samples < 0:
        raise InputError(f"{name} must be 'auto' or a non-negative integer, got {samples!r}")
    return int(samples)


def match(a, b, filters="default", k=None, init=None, nn_method="auto", cache_dir=None,
          samples="auto", p2p_init=None, laplacian="auto", unflip=True,
          contest_samples="auto", jobs=1):  # fmt: skip
    """Match mesh a to mesh b.

    Parameters
    ----------
    a, b : a mesh file path, a (V, F) pair of arrays, or a :class:`sfop.Shape`
        from :func:`sfop.prepare`.
    filters : preset name, JSON path, dict or :class:`sfop.filters.Schedule`.
    k : eigenpairs to compute (default: 200, or what the schedule needs if more,
        capped below the vertex count). Spectral sizes above k are clipped to k.
    init : dict overriding the schedule's ``init`` block (keys of
        :class:`sfop.init.InitSettings`: ``k``, ``descriptor_step``, ``weights``,
        ``orientation``, ``candidates``, ``refined``, ``directions``).
    nn_method : nearest-neighbour search, "auto", "kdtree" or "matmul".
    cache_dir : optional folder of cached spectra (``sfop prepare``).
    samples : refinement on farthest-point samples: an int (0: dense), or
        "auto" (5,000 samples when a mesh has more than 10,000 vertices). The
        final point map is always dense.
    contest_samples : the contest refines its hypotheses on this many
        farthest-point samples per shape (an int; 0: at the resolution of
        ``samples``), then some of them again at that resolution (:func:`_settle`);
        the winner is chosen among those. A candidate whose map on these samples
        is, after the schedule's first stage, the same as an earlier hypothesis's
        stops there (``MatchResult.merged``, see :func:`_same_map_test`). Those
        refinements, and ``p2p_init``'s,
        run coarse to fine: every step below the schedule's largest size on these
        samples, the steps at that size at the resolution of ``samples`` (a best
        map still suspect is refined again at that resolution throughout).
        "auto": :data:`sfop.constants.CONTEST_SAMPLES` where that at least halves
        the nearest-neighbour work.
    p2p_init : optional (n_a,) initial point map a -> b (from landmarks, another
        method, or a previous ``MatchResult.p2p_init``); skips the initial-map step.
    laplacian : "auto" (cotangent, robust where it is not valid), "cotan", "robust".
    unflip : look for a partly mirrored map after refinement and correct it
        (:func:`sfop.symmetry.correct_flips`); costs nothing when the map is consistent.
    jobs : prepare the two shapes (spectra, descriptors) in up to this many
        processes at once: an int >= 1 or "auto" (see :func:`sfop.shape.prepare_all`).

    Every argument and both meshes are read and checked before any spectrum is
    computed. Meshes with repairable defects (see :func:`sfop.repair.repair_mesh`)
    are matched on their working copies; ``p2p`` and ``p2p_init`` always index the
    input vertices.

    Returns
    -------
    MatchResult
    """
    t0 = time.perf_counter()
    timings = Timings()
    schedule = get_schedule(filters)
    settings = InitSettings.from_blocks(schedule.init, init)
    check_laplacian(laplacian)
    _samples_count(samples, 0, 0)  # checked now, counted once the working meshes are known
    _contest_count(contest_samples, (0, 0))
    jobs_count(jobs, 2)
    if k is not None and (not isinstance(k, (int, np.integer)) or isinstance(k, bool) or k < 2):
        raise InputError(f"k must be an integer >= 2, got {k!r}")
    # read and check both meshes first: a bad second mesh fails before any spectrum
    meshes = [m if isinstance(m, Shape) else load_surface(m) for m in (a, b)]
    n_input = [m.n_input for m in meshes]
    if p2p_init is not None:
        p2p_init = np.asarray(p2p_init)
        if (p2p_init.shape != (n_input[0],) or not np.issubdtype(p2p_init.dtype, np.number)
                or not (p2p_init % 1 == 0).all() or p2p_init.min() < 0
                or p2p_init.max() >= n_input[1]):  # fmt: skip
            raise InputError(f"p2p_init must hold one vertex of b (0..{n_input[1] - 1}) "
                             f"per vertex of a ({n_input[0]})")  # fmt: skip
    timings.read = time.perf_counter() - t0
    need, k0 = spectral_sizes(schedule, settings)
    todo = [i for i, m in enumerate(meshes) if not isinstance(m, Shape)]
    shapes = list(meshes)
    prepared = prepare_timed([meshes[i] for i in todo], jobs, k=k, k_default=need, k_min=k0,
                              cache_dir=cache_dir, laplacian=laplacian)  # fmt: skip
    for i, p in zip(todo, prepared):
        shapes[i] = p.shape
        setattr(timings, f"spectrum_{'ab'[i]}", p.seconds)
    sa, sb = shapes
    kk = min(sa.spectrum.k, sb.spectrum.k)
    if schedule.k_max > kk:
        log.warning("%s: spectral sizes above k=%d are clipped to %d", schedule.name, kk, kk)
    n_samples = _samples_count(samples, sa.spectrum.n_vertices, sb.spectrum.n_vertices)
    t = time.perf_counter()
    subset = None
    if n_samples:
        subset = (sa.fps(n_samples), sb.fps(n_samples))
        log.info("refining on %d samples per shape", len(subset[0]))
    sizes = (sa.spectrum.n_vertices, sb.spectrum.n_vertices) if subset is None else tuple(map(len, subset))
    n_contest = _contest_count(contest_samples, sizes) if settings.candidates else 0
    contest = (sa.fps(n_contest), sb.fps(n_contest)) if n_contest else subset
    if n_contest:
        log.info("contest on %d samples per shape", n_contest)
    timings.sampling = time.perf_counter() - t
    run = _Run(schedule=schedule, nn_method=nn_method, unflip=unflip, subset=subset, timings=timings,
               contest=contest, coarse=contest if n_contest else None)  # fmt: skip
    hypotheses, unsure, chosen = [], [], None
    t = time.perf_counter()
    if p2p_init is not None:
        start = sb.repair.nearest[p2p_init.astype(np.int64)[sa.repair.original]]
        if subset is not None:
            start = start[subset[0]]  # on the samples of a, as refine expects
        C0 = None
        timings.init = time.perf_counter() - t
        p2p, C = _refine_map(sa, sb, start, run, subset)
    elif settings.candidates:
        hypotheses = _contest(sa, sb, settings, run)
        if contest is subset:
            best = pick_winner(hypotheses)
            chosen = next(i for i, h in enumerate(hypotheses) if h is best)
            unsure = doubts(hypotheses, sa.spectrum, sb.spectrum)
        else:
            sampled = hypotheses
            hypotheses, chosen = _settle(sa, sb, sampled, run, settings)
            best = hypotheses[chosen]
            # the scores of one resolution compared: the samples' (a hypothesis
            # refined again may also be torn at full resolution)
            unsure = doubts(sampled, sa.spectrum, sb.spectrum, best=sampled[chosen])
            if best.suspect and not sampled[chosen].suspect:
                unsure += doubts([best], sa.spectrum, sb.spectrum)
        p2p, C, C0, start = best.p2p, best.C, best.C0, best.start
        for line in unsure:
            log.warning("%s -> %s: unsure: %s", sa.name, sb.name, line)
    else:
        C0 = initial_fmap(sa, sb, k0=settings.k, descriptor_step=settings.descriptor_step,
                          weights=settings.weights, orientation=settings.orientation)  # fmt: skip
        start = point_map(C0, sa, sb, subset, nn_method)
        timings.init = time.perf_counter() - t
        p2p, C = _refine_map(sa, sb, start, run, subset)
    p2p = sa.repair.pull_map(p2p, sb.repair)
    start = sa.repair.pull_map(start, sb.repair) if subset is None else None
    timings.total = time.perf_counter() - t0
    return MatchResult(p2p=p2p, fmap=C, fmap_init=C0, timings=timings, p2p_init=start,
                       hypotheses=hypotheses, unsure=unsure, chosen=chosen, merged=run.merged)  # fmt: skip
