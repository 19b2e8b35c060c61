"""The whole data flow in one call: :func:`match`.

mesh -> spectrum (:mod:`sfop.shape`) -> candidate initial maps (:mod:`sfop.init`)
-> filter-bank refinement (:mod:`sfop.refine`) -> partial-flip correction
(:mod:`sfop.symmetry`) -> the hypothesis contest (:mod:`sfop.contest`) -> dense
point map (:class:`sfop.result.MatchResult`). The options are declared once, in
:class:`sfop.options.MatchOptions`.
"""

import dataclasses
import inspect
import logging
import time

import numpy as np

from .constants import DEFAULT_K
from .contest import search
from .errors import InputError
from .init import initial_fmap, point_map
from .landmarks import check_landmarks
from .options import MatchOptions, contest_count, options_doc, sample_count
from .parallel import jobs_count
from .partial import coverage
from .result import MatchResult, Timings
from .sampling import sample_pairs
from .settle import Run, refine_map
from .shape import Shape, Surface, load_surface, prepare_timed

log = logging.getLogger("sfop")


def spectral_sizes(schedule, settings):
    """``(k_default, k_min)``: the eigenpairs a match with this schedule and these
    :class:`sfop.init.InitSettings` asks of each shape, and the fewest it can use."""
    k0 = max([settings.k] + [c.k for c in settings.candidates])
    return max(schedule.k_max, k0, DEFAULT_K), k0


def match(
    a, b, filters="default", *, p2p_init=None, landmarks=None, cache_dir=None, jobs=1, options=None, **kwargs
):
    """Match mesh a to mesh b.

        Parameters
        ----------
        a, b : a mesh file path, a (V, F) pair of arrays, a (V, None) point cloud, or a
            :class:`sfop.Shape` from :func:`sfop.prepare`.
        p2p_init : optional (n_a,) initial point map a -> b (from landmarks, another
            method, or a previous ``MatchResult.p2p_init``); skips the initial-map step.
        landmarks : optional known correspondences ``(idx_a, idx_b)`` (two equal-length
            sequences of input vertex indices, or an (L, 2) array, or
            :class:`sfop.landmarks.Landmarks`): the distances to them join the descriptors,
            a hypothesis that sends more of them away from their partners loses, every
            refinement step keeps them, and the map returned sends ``idx_a[l]`` to
            ``idx_b[l]``. One or two settle a left/right or front/back question.
        cache_dir : optional folder of cached spectra (``sfop prepare``).
        jobs : prepare the two shapes (spectra, descriptors) in up to this many
            processes at once: an int >= 1 or "auto" (see :func:`sfop.shape.prepare_all`).
        options : a :class:`sfop.options.MatchOptions`, instead of the keywords below
            (which then update it).
    {options}

        Every argument and both meshes are read and checked before any spectrum is
        computed. Meshes with repairable defects (see :func:`sfop.repair.repair_mesh`)
        are matched on their working copies; ``p2p`` and ``p2p_init`` always index the
        input vertices. A contest on samples refines every hypothesis on
        ``contest_samples`` samples, then the best (and its close rivals) again at the
        resolution of ``samples``, coarse to fine (:func:`sfop.settle.settle`); a
        candidate that is the same map as an earlier one after the schedule's first
        stage stops there (``MatchResult.merged``).

        Returns
        -------
        :class:`sfop.result.MatchResult`
    """
    t0 = time.perf_counter()
    timings = Timings()
    opts = _options(filters, options, kwargs)
    settings = opts.init_settings
    schedule = opts.filters
    jobs_count(jobs, 2)
    # read and check both meshes first: a bad second mesh fails before any spectrum
    meshes = [m if isinstance(m, (Shape, Surface)) else load_surface(m) for m in (a, b)]
    p2p_init = _checked_start(p2p_init, *(m.n_input for m in meshes))
    landmarks = check_landmarks(landmarks, *(m.n_input for m in meshes))
    timings.read = time.perf_counter() - t0
    need, k0 = spectral_sizes(schedule, settings)
    todo = [i for i, m in enumerate(meshes) if not isinstance(m, Shape)]
    shapes = list(meshes)
    prepared = prepare_timed(
        [meshes[i] for i in todo],
        jobs,
        k=opts.k,
        k_default=need,
        k_min=k0,
        cache_dir=cache_dir,
        laplacian=opts.laplacian,
    )
    for i, p in zip(todo, prepared, strict=True):
        shapes[i] = p.shape
        setattr(timings, f"spectrum_{'ab'[i]}", p.seconds)
    sa, sb = shapes
    cover = coverage(sa, sb)
    k = min(sa.spectrum.k, sb.spectrum.k)
    if schedule.k_max > k:
        log.warning("%s: spectral sizes above k=%d are clipped to %d", schedule.name, k, k)
    # a start of the user's is refined coarse to fine too, through the contest's samples
    work = None if landmarks is None else landmarks.on_working(sa, sb)
    run = _run(sa, sb, opts, timings, bool(settings.candidates), work)
    hypotheses, unsure, chosen, confidence = [], [], None, None
    if p2p_init is not None:
        with timings.stage("init"):
            start = sb.repair.nearest[p2p_init[sa.repair.original]]
            if run.pairs is not None:
                start = start[run.pairs[0]]  # on the samples of a, as refine expects
        C0 = None
        p2p, C = refine_map(sa, sb, start, run)
    elif settings.candidates:
        decision = search(sa, sb, settings, run)
        hypotheses, chosen, unsure, confidence = (
            decision.hypotheses,
            decision.chosen,
            decision.unsure,
            decision.confidence,
        )
        best = hypotheses[chosen]
        p2p, C, C0, start = best.p2p, best.C, best.C0, best.start
        if unsure:
            unsure[-1] += _deciders(landmarks)
    else:
        with timings.stage("init"):
            C0 = initial_fmap(
                sa,
                sb,
                k0=settings.k,
                descriptor_step=settings.descriptor_step,
                weights=settings.weights,
                orientation=settings.orientation,
                landmarks=work,
            )
            start = point_map(C0, sa, sb, run.pairs, opts.nn_method)
        p2p, C = refine_map(sa, sb, start, run)
    part = cover.doubt()
    if part is not None:
        unsure.append(part)
        if confidence is not None:
            confidence = dataclasses.replace(confidence, value=0.0, level="low")
    for line in unsure:
        # marked: a batch reports a pair's unsure lines in its summary instead
        log.warning("%s -> %s: unsure: %s", sa.name, sb.name, line, extra={"sfop_unsure": True})
    p2p = sa.repair.pull_map(p2p, sb.repair)
    start = sa.repair.pull_map(start, sb.repair) if run.pairs is None else None
    if landmarks is not None:
        p2p[landmarks.a] = landmarks.b
    timings.total = time.perf_counter() - t0
    return MatchResult(
        p2p=p2p,
        fmap=C,
        fmap_init=C0,
        timings=timings,
        p2p_init=start,
        hypotheses=hypotheses,
        unsure=unsure,
        confidence=confidence,
        chosen=chosen,
        merged=run.merged,
        stopped=run.stopped,
        coverage=cover,
    )


def _options(filters, options, kwargs):
    """The :class:`MatchOptions` of one call: ``options`` (or the defaults) updated by
    ``filters`` (when not the default) and the keywords, each checked."""
    cls = type(options) if isinstance(options, MatchOptions) else MatchOptions
    unknown = sorted(set(kwargs) - set(cls.names()))
    if unknown:
        raise TypeError(f"match() got an unexpected keyword argument {unknown[0]!r}")
    if options is None:
        return MatchOptions(filters=filters, **kwargs)
    if not isinstance(options, MatchOptions):
        raise InputError(f"options must be a MatchOptions, got {type(options).__name__}")
    if filters != "default":
        kwargs = dict(kwargs, filters=filters)
    # replace() checks the result again (__post_init__) and keeps a subclass's fields
    return dataclasses.replace(options, **kwargs) if kwargs else options


def _checked_start(p2p_init, n_a, n_b):
    """``p2p_init`` as an int64 map of a's input vertices into b's, or None."""
    if p2p_init is None:
        return None
    p = np.asarray(p2p_init)
    if (
        p.shape != (n_a,)
        or not np.issubdtype(p.dtype, np.number)
        or not (p % 1 == 0).all()
        or p.min() < 0
        or p.max() >= n_b
    ):
        raise InputError(f"p2p_init must hold one vertex of b (0..{n_b - 1}) per vertex of a ({n_a})")
    return p.astype(np.int64)


def _deciders(landmarks):
    """What would decide a pair sfop is unsure of: the end of its last doubt."""
    if landmarks is None:
        return (
            "; a few landmarks would decide it (sfop match --landmarks FILE, one 'i j' pair of "
            "source and target vertices a line; sfop.match(..., landmarks=(ia, ib))), or other "
            "shapes of a collection (sfop batch checks its maps against each other; --consistent "
            "replaces those that disagree)"
        )
    return (
        f"; the {len(landmarks)} landmark(s) given did not: more landmarks, or other shapes of a "
        "collection (sfop batch, --consistent), would"
    )


def _run(sa, sb, opts, timings, contested, landmarks=None):
    """The :class:`sfop.settle.Run` of a match: its samples, and the contest's own (each
    with the landmarks among them)."""

    def pairs(n):
        return sample_pairs(sa, sb, n, landmarks)

    with timings.stage("sampling"):
        n_samples = sample_count(opts.samples, sa.spectrum.n_vertices, sb.spectrum.n_vertices)
        samples = None
        if n_samples:
            samples = pairs(n_samples)
            log.info("refining on %d samples per shape", len(samples[0]))
        sizes = tuple(map(len, samples)) if samples else (sa.spectrum.n_vertices, sb.spectrum.n_vertices)
        n_contest = contest_count(opts.contest_samples, sizes) if contested else 0
        contest_samples = pairs(n_contest) if n_contest else None
        if n_contest:
            log.info("contest on %d samples per shape", n_contest)
    return Run(
        schedule=opts.filters,
        nn_method=opts.nn_method,
        unflip=opts.unflip,
        timings=timings,
        settings=opts.contest,
        pairs=samples,
        contest_pairs=contest_samples,
        landmarks=landmarks,
    )


def _signature():
    """match()'s signature: its own parameters, then every :class:`MatchOptions` field."""
    own = inspect.signature(match).parameters
    params = [p for name, p in own.items() if name != "kwargs"]
    defaults = MatchOptions.__dataclass_fields__
    for name in MatchOptions.names():
        if name == "filters":
            continue
        f = defaults[name]
        default = f.default if f.default_factory is dataclasses.MISSING else f.default_factory()
        params.append(inspect.Parameter(name, inspect.Parameter.KEYWORD_ONLY, default=default))
    return inspect.Signature(params)


match.__doc__ = match.__doc__.replace("{options}", options_doc())
match.__signature__ = _signature()
