"""Refinement schedules fitted to a collection (``sfop fit``): no network, derivative-free.

What is fitted is a :class:`sfop.design.Design` (a schedule of the default's form: the
warm-up's last size, the bank's family, filters and damping, its last size, growth and
iterations). The objective (:func:`evaluate`) is the mean error of the maps that a
design's refinement makes from sfop's own starts: for each training pair, the start of
the winning hypothesis of a match with the base schedule (the contest is not run again,
:func:`prepare_pairs`). With ground truth the error is the geodesic error (x100, per
square root of area) at :data:`sfop.constants.FIT_ROWS` ground-truth points; with
landmarks only, pair i holds its landmark i mod L out, is started and refined with the
others, and the error is the held-out landmark's geodesic distance from its partner (the
same unit), while a design whose maps cover the targets less evenly than the base's
(coverage defect, :mod:`sfop.score`) on significantly more pairs than not
(:meth:`Score.covers_worse`) is refused: a few landmarks are placed better by a bank
that piles the map up (TOSCA_r gorilla -> man: the held-out landmark error 12.9 -> 9.4,
the geodesic error 6.54 -> 6.88, the coverage defect 0.308 -> 0.338).

The search (:func:`fit`) is a coordinate descent from the base schedule's own design:
each round refines the training pairs with every neighbour of the best design so far
(:meth:`sfop.design.Design.neighbours`) on :data:`sfop.constants.FIT_SAMPLES` samples per
shape and keeps the best one that lowers the objective by more than
:data:`sfop.constants.FIT_TOLERANCE`; designs that cost more than ``max_cost`` times the
base (:meth:`sfop.design.Design.cost`) are not tried. The best design and the base are
then compared at the match's resolution (:func:`sfop.match` from the same starts); the
base is kept when the fitted design does not beat it there. :func:`test` measures
schedules on test pairs as a user runs them, contest included.
"""

import contextlib
import dataclasses
import logging
import os
import time

import numpy as np
from scipy.stats import binom
from threadpoolctl import threadpool_limits

from .batch import Pair, batch_log
from .constants import (
    FIT_COST,
    FIT_ROUNDS,
    FIT_ROWS,
    FIT_SAMPLES,
    FIT_SIGNIFICANCE,
    FIT_TOLERANCE,
)
from .design import Design, design_of, schedule_of
from .errors import FilterBankError, InputError
from .evaluate import Geodesics
from .init import point_map
from .io import read_ground_truth
from .landmarks import Landmarks, pair_landmarks, read_landmark_dir
from .parallel import fork_map, jobs_count
from .pipeline import match, spectral_sizes
from .refine import refine
from .sampling import sample_pairs
from .score import map_score
from .shape import load_surface, prepare_timed

log = logging.getLogger("sfop")


# ----------------------------------------------------------------------------- training pairs
@dataclasses.dataclass
class Truth:
    """What a pair's map is measured against: ``rows_a`` (R,) working vertices of a and
    ``dist`` (R, n_b) float32, the geodesic distance on b from each one's partner to every
    vertex of b, per square root of b's area."""

    rows_a: np.ndarray
    dist: np.ndarray

    def error(self, p2p):
        """Mean distance (x100) of the map's images of ``rows_a`` from their partners."""
        p2p = np.asarray(p2p, dtype=np.int64)
        return 100.0 * float(self.dist[np.arange(len(self.rows_a)), p2p[self.rows_a]].mean())


@dataclasses.dataclass
class FitPair:
    """One training (or test) pair: its prepared shapes, the start the refinement goes
    from (working vertices of b for every vertex of a), the landmarks it is refined with
    (working meshes; None: none), and its :class:`Truth`."""

    pair: Pair
    shape_a: object
    shape_b: object
    start: np.ndarray = None
    landmarks: object = None  # Landmarks given to sfop.match (input vertices)
    anchors: object = None  # the same on the working meshes, with their distances
    truth: Truth = None


@dataclasses.dataclass
class Data:
    """The inputs of a fit: the pairs, each with its ground truth (``gt_dir``, STEM.vts
    files) or its landmarks (``landmarks_dir``, STEM.txt files), and which of them the
    objective measures (``objective``: "truth" or "landmarks")."""

    pairs: list
    gt_dir: str = None
    landmarks_dir: str = None
    objective: str = None
    one_based: bool = False
    lists: dict = dataclasses.field(init=False, default_factory=dict)  # stem -> LandmarkList

    def __post_init__(self):
        if not self.pairs:
            raise InputError("no training pairs")
        if self.objective is None:
            self.objective = "truth" if self.gt_dir else "landmarks"
        if self.objective not in ("truth", "landmarks"):
            raise InputError(f"objective must be 'truth' or 'landmarks', got {self.objective!r}")
        if self.objective == "truth" and not self.gt_dir:
            raise InputError("a fit on ground truth needs its folder (--gt-dir)")
        if self.objective == "landmarks" and not self.landmarks_dir:
            raise InputError("a fit without ground truth needs landmarks (--landmarks-dir)")
        stems = [_stem(p) for pr in self.pairs for p in (pr.source, pr.target)]
        for d in (self.gt_dir, self.landmarks_dir):
            if d is not None and not os.path.isdir(d):
                raise InputError(f"{d}: no such folder")
        if self.objective == "truth":
            for s in dict.fromkeys(stems):
                if not os.path.exists(os.path.join(self.gt_dir, s + ".vts")):
                    raise InputError(f"{os.path.join(self.gt_dir, s + '.vts')}: no ground truth for {s}")
        if self.landmarks_dir:
            self.lists = read_landmark_dir(self.landmarks_dir, stems, self.one_based)
            if self.objective == "landmarks":
                for s in dict.fromkeys(stems):
                    if s not in self.lists:
                        raise InputError(
                            f"{os.path.join(self.landmarks_dir, s + '.txt')}: no landmarks for {s}"
                        )
                n = len(next(iter(self.lists.values())).vertices)
                if n < 2:
                    raise InputError(
                        f"{self.landmarks_dir}: a fit on landmarks needs 2 or more per shape, got {n}"
                    )


def _stem(path):
    return os.path.splitext(os.path.basename(path))[0]


def _gt(data, path, n):
    file = os.path.join(data.gt_dir, _stem(path) + ".vts")
    v = read_ground_truth(file)[:, 0]
    if v.max() >= n:
        raise InputError(f"{file}: vertex {v.max() + 1} out of range for {path} ({n} vertices)")
    return v


def _kept_indices(shape, path):
    rep = shape.repair
    if rep.changed and not np.array_equal(rep.original, np.arange(rep.n_input)):
        raise InputError(f"{path}: fitting on ground truth needs a mesh whose vertices were kept")


def load_pairs(data, options, cache_dir=None, jobs=1, progress=None, held_out=True):
    """The :class:`FitPair` list of ``data`` without starts: shapes prepared once each
    (``cache_dir``) as a match with ``options`` prepares them, each pair's :class:`Truth`.
    With the landmarks objective and ``held_out``, pair i holds its landmark i mod L out:
    it is matched with the others and measured at that one."""
    paths = list(dict.fromkeys(p for pr in data.pairs for p in (pr.source, pr.target)))
    surfaces = [load_surface(p) for p in paths]
    need, k0 = spectral_sizes(options.filters, options.init_settings)
    shapes = {}
    step = jobs_count(jobs, len(paths))
    for i in range(0, len(paths), step):
        done = prepare_timed(
            surfaces[i : i + step],
            step,
            k=options.k,
            k_default=need,
            k_min=k0,
            cache_dir=cache_dir,
            laplacian=options.laplacian,
        )
        shapes.update(zip(paths[i : i + step], (p.shape for p in done), strict=True))
        if progress:
            progress("spectra", min(i + step, len(paths)), len(paths))
    out = []
    for i, pr in enumerate(data.pairs):
        sa, sb = shapes[pr.source], shapes[pr.target]
        fp = FitPair(pr, sa, sb)
        la, lb = data.lists.get(_stem(pr.source)), data.lists.get(_stem(pr.target))
        if la is not None and lb is not None:
            fp.landmarks = pair_landmarks(la, lb, sa.n_input, sb.n_input)
        if data.objective == "truth":
            for s, p in ((sa, pr.source), (sb, pr.target)):
                _kept_indices(s, p)
            ga, gb = _gt(data, pr.source, sa.n_input), _gt(data, pr.target, sb.n_input)
            if len(ga) != len(gb):
                raise InputError(
                    f"{pr.source} -> {pr.target}: {len(ga)} ground-truth points on the source, "
                    f"{len(gb)} on the target"
                )
            # a seeded random choice: an unbiased estimate of the error over every point
            rows = np.sort(np.random.default_rng(0).choice(len(ga), min(FIT_ROWS, len(ga)), replace=False))
            fp.truth = _truth(sa, sb, ga[rows], gb[rows])
        elif held_out:
            keep = np.arange(len(fp.landmarks)) != i % len(fp.landmarks)
            fp.truth = _truth(sa, sb, fp.landmarks.a[~keep], fp.landmarks.b[~keep])
            fp.landmarks = Landmarks(fp.landmarks.a[keep], fp.landmarks.b[keep])
        if fp.landmarks is not None:
            fp.anchors = fp.landmarks.on_working(sa, sb)
        out.append(fp)
    return out


def prepare_pairs(data, options, cache_dir=None, jobs=1, progress=None):
    """:func:`load_pairs`, each with its start: the functional map of the winning
    hypothesis of a match with ``options`` (its schedule is the fit's base), read densely."""
    out = load_pairs(data, options, cache_dir, jobs, progress)

    def start(fp):
        res = match(fp.shape_a, fp.shape_b, options=options, landmarks=fp.landmarks)
        h = res.winner
        return _dense_start(fp, res, None if h is None else h.C_start, options.nn_method)

    for fp, s in zip(out, _each(start, out, jobs, progress, "starts"), strict=True):
        fp.start = s
    return out


def _forked(fn, pairs, jobs):
    """``[fn(fp) for fp in pairs]``, ``jobs`` processes at once (:func:`sfop.parallel.fork_map`,
    one BLAS thread each), the pairs' unsure lines left out (:class:`sfop.batch.BatchLog`)."""
    limits = threadpool_limits(limits=1, user_api="blas") if jobs > 1 else contextlib.nullcontext()
    with limits, batch_log():
        return fork_map(fn, pairs, jobs)


def _each(fn, pairs, jobs, progress, what):
    """:func:`_forked` ``jobs`` pairs at a time, with ``progress(what, done, total)`` after each."""
    out = []
    for i in range(0, len(pairs), max(1, jobs)):
        out += _forked(fn, pairs[i : i + max(1, jobs)], jobs)
        if progress:
            progress(what, len(out), len(pairs))
    return out


def _working_map(fp, p2p):
    """A map of input vertices (as :func:`sfop.match` returns it) on the working meshes."""
    return fp.shape_b.repair.nearest[np.asarray(p2p)[fp.shape_a.repair.original]]


def _dense_start(fp, res, C, nn_method):
    if C is not None:
        return point_map(C, fp.shape_a, fp.shape_b, None, nn_method)
    if res.p2p_init is not None:  # no contest: the start read from the initial map
        return _working_map(fp, res.p2p_init)
    raise InputError(f"{fp.pair.source} -> {fp.pair.target}: the base schedule gave no start to refine")


def _truth(shape_a, shape_b, rows_a, rows_b):
    """:class:`Truth` of input vertices ``rows_a`` of a and their partners ``rows_b`` on b,
    both on the working meshes (the vertices kept, or those nearest to the input's)."""
    ra = shape_a.repair.nearest[np.asarray(rows_a, dtype=np.int64)]
    rb = shape_b.repair.nearest[np.asarray(rows_b, dtype=np.int64)]
    geo = Geodesics(shape_b.spectrum.vertices, shape_b.spectrum.faces)
    d = geo.distances(rb) / np.sqrt(geo.area)
    d[~np.isfinite(d)] = np.nanmax(np.where(np.isfinite(d), d, np.nan))
    return Truth(ra, d.astype(np.float32))


# ----------------------------------------------------------------------------- the objective
@dataclasses.dataclass
class Score:
    """The objective of one design on the training pairs: ``error`` (the mean), and per
    pair its ``errors`` and the ``coverage`` defects of its maps (:mod:`sfop.score`)."""

    error: float
    errors: list
    coverage: list

    def covers_worse(self, base):
        """Why the maps cover the targets less evenly than ``base``'s (a paired sign test
        over the pairs, one-sided at :data:`sfop.constants.FIT_SIGNIFICANCE`), or ""."""
        worse = int(np.sum(np.asarray(self.coverage) > np.asarray(base.coverage)))
        n = len(self.coverage)
        if binom.sf(worse - 1, n, 0.5) < FIT_SIGNIFICANCE:
            return f"its maps cover the target less evenly than the base's on {worse} of {n} pairs"
        return ""


def evaluate(schedule, pairs, jobs=1, dense=False):
    """:class:`Score` of ``schedule`` (a :class:`sfop.filters.Schedule`): each pair refined from
    its start on :data:`FIT_SAMPLES` samples (``dense``: as :func:`sfop.match` refines a
    start at the match's resolution)."""

    def one(fp):
        sa, sb = fp.shape_a, fp.shape_b
        if dense:
            start = sa.repair.pull_map(fp.start, sb.repair)  # as sfop.match takes it
            res = match(sa, sb, schedule, p2p_init=start, landmarks=fp.landmarks)
            p2p = _working_map(fp, res.p2p)
        else:
            samples = sample_pairs(sa, sb, FIT_SAMPLES, fp.anchors)
            on = None if len(samples[0]) >= sa.spectrum.n_vertices else samples
            p2p = refine(fp.start, sa.spectrum, sb.spectrum, schedule, pairs=on, anchors=fp.anchors)[0]
        return _measured(fp, p2p)

    return _score(_forked(one, pairs, jobs))


def _measured(fp, p2p):
    """(error, coverage defect) of a working map of a pair."""
    return fp.truth.error(p2p), map_score(fp.shape_a.spectrum, fp.shape_b.spectrum, p2p).coverage


def _score(got):
    """:class:`Score` of (error, coverage defect) pairs."""
    errors = [e for e, _ in got]
    return Score(float(np.mean(errors)), errors, [c for _, c in got])


@dataclasses.dataclass
class Trial:
    """One design tried by the search: its round, design and :class:`Score` (None: refused)."""

    round: int
    design: Design
    score: Score = None
    refused: str = ""


@dataclasses.dataclass
class FitResult:
    """What :func:`fit` found: the ``base`` and ``best`` designs, each scored on samples
    (``base_score``, ``best_score``) and at the match's resolution (``base_final``,
    ``final``), whether the best replaced the base (``fitted``), every :class:`Trial`,
    and the seconds spent."""

    base: Design
    best: Design
    base_score: Score
    best_score: Score
    base_final: Score
    final: Score
    fitted: bool
    trials: list
    seconds: float
    objective: str

    @property
    def design(self):
        """The design kept: the best, when it replaced the base, else the base."""
        return self.best if self.fitted else self.base

    @property
    def kept(self):
        """The kept design's :class:`Score` at the match's resolution."""
        return self.final if self.fitted else self.base_final

    def record(self, base_name, pair_names):
        """What a fitted schedule's ``"fit"`` block says of this fit (docs/schedules.md)."""
        return {
            "base": base_name,
            "objective": self.objective,
            "fitted": self.fitted,
            "design": dataclasses.asdict(self.design),
            "train": {
                "pairs": list(pair_names),
                "error": round(self.kept.error, 4),
                "base_error": round(self.base_final.error, 4),
                "base_on_samples": round(self.base_score.error, 4),
                "best_tried": {
                    "design": self.best.label(),
                    "error": round(self.final.error, 4),
                    "on_samples": round(self.best_score.error, 4),
                },
            },
            "designs_tried": len(self.trials),
            "trials": [
                {"round": t.round, "design": t.design.label()}
                | ({"error": round(t.score.error, 4)} if t.score is not None else {})
                | ({"refused": t.refused} if t.refused else {})
                for t in self.trials
            ],
            "seconds": round(self.seconds, 1),
        }


def fit(pairs, base_schedule, objective="truth", jobs=1, progress=None, rounds=FIT_ROUNDS, max_cost=FIT_COST):
    """Fit a :class:`Design` to prepared training ``pairs`` (:func:`prepare_pairs`) from the
    design of ``base_schedule``: a :class:`FitResult`. Designs whose nominal work
    (:meth:`Design.cost`) is above ``max_cost`` times the base's are not tried.
    ``progress(what, done, total)`` is called after each design tried."""
    t0 = time.perf_counter()
    base = design_of(base_schedule)
    if base is None:
        raise InputError(
            f"{base_schedule.name}: sfop fit starts from a schedule of the default's form (a ZoomOut "
            "warm-up over evenly spaced sizes, then at most one Meyer bank over evenly spaced sizes "
            "and iterations at its last size)"
        )
    k = min(min(fp.shape_a.spectrum.k, fp.shape_b.spectrum.k) for fp in pairs)
    limit = max_cost * base.cost()

    def schedule(d):
        return schedule_of(d, base_schedule, "fit", d.label())

    def score(d):
        try:
            return evaluate(schedule(d), pairs, jobs)
        except FilterBankError as exc:
            log.info("design %s refused: %s", d.label(), exc)
            return None

    trials = [Trial(0, base, score(base))]
    best = trials[0]
    if best.score is None:
        raise InputError(f"{base_schedule.name}: the base schedule cannot refine these pairs")
    tried = {base}
    log.info("fit: the base, %s: %.3f on samples", base.label(), best.score.error)
    for r in range(1, rounds + 1):
        round_best = None
        todo = [d for d in best.design.neighbours(k) if d not in tried]
        for n, d in enumerate(todo, start=1):
            tried.add(d)
            t = Trial(r, d)
            if d.cost() > limit:
                t.refused = f"costs {d.cost() / base.cost():.2f} times the base"
            else:
                t.score = score(d)
                if t.score is None:
                    t.refused = "its bank vanishes at an eigenvalue"
                elif objective == "landmarks":
                    t.refused = t.score.covers_worse(trials[0].score)
            trials.append(t)
            if not t.refused and (round_best is None or t.score.error < round_best.score.error):
                round_best = t
            if progress:
                progress(f"round {r}", n, len(todo))
        log.info(
            "fit round %d: %d designs tried, best %s: %s",
            r,
            len(todo),
            "none" if round_best is None else f"{round_best.score.error:.3f}",
            "-" if round_best is None else round_best.design.label(),
        )
        if round_best is None or round_best.score.error > (1 - FIT_TOLERANCE) * best.score.error:
            break
        best = round_best
    base_final = evaluate(schedule(base), pairs, jobs, dense=True)
    final = base_final if best.design == base else evaluate(schedule(best.design), pairs, jobs, dense=True)
    fitted = best.design != base and final.error < base_final.error
    return FitResult(
        base=base,
        best=best.design,
        base_score=trials[0].score,
        best_score=best.score,
        base_final=base_final,
        final=final,
        fitted=fitted,
        trials=trials,
        seconds=time.perf_counter() - t0,
        objective=objective,
    )


def test(pairs, schedules, options, jobs=1, progress=None):
    """Each schedule of ``schedules`` ({name: Schedule}) on test ``pairs`` (:func:`load_pairs`)
    as a user runs it: :func:`sfop.match` with the pair's landmarks, its contest included;
    {name: :class:`Score`} measured as the fit measures (:class:`Truth`)."""
    out = {}
    for name, sch in schedules.items():
        opts = dataclasses.replace(options, filters=sch)

        def one(fp, opts=opts):
            res = match(fp.shape_a, fp.shape_b, options=opts, landmarks=fp.landmarks)
            return _measured(fp, _working_map(fp, res.p2p))

        out[name] = _score(_each(one, pairs, jobs, progress, f"test {name}"))
    return out
