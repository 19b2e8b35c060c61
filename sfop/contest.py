"""Step 4c: the hypothesis contest. Several refined maps compete; one rule picks.

A :class:`Hypothesis` is one candidate initial map (:func:`sfop.init.rank_initial_maps`)
refined with the schedule and scored (:mod:`sfop.score`). :class:`Ranking` holds
every decision taken over a list of them, by one rule with the thresholds of
:class:`ContestSettings`: the winner, whether two are alike in score, whether they
are different maps, whether one is suspect, and the doubts reported to the user.

The refinements run at one of two resolutions (:class:`Resolution`): the match's
own (every vertex, or its samples), or the contest's fewer samples, where every
hypothesis is refined first when a :class:`Run` has them; the best (and its close
rivals) are then refined again at the match's resolution (:func:`settle`).
"""

import dataclasses
import enum
import functools
import logging

import numpy as np

from .constants import (
    DESCRIPTOR_MARGIN,
    RECOMBINE_DIRICHLET,
    SAME_SHARE,
    SCORED_DIRICHLET,
    SUSPECT_COVERAGE,
    SUSPECT_DIRICHLET,
    TURNED_DESCRIPTOR,
    TURNED_STOP,
    UNSURE_APART,
    UNSURE_MARGIN,
    UNSURE_SHARE,
)
from .init import fmap_operators, orientation_ratio, point_map, rank_initial_maps, to_refine
from .landmarks import landmark_misses
from .pointmap import fmap_from_pointmap
from .refine import Checkpoint, refine
from .sampling import sample_area
from .score import MapScore, descriptor_residual, map_score
from .symmetry import flip_region, map_stretch, orientation_field, shape_turn, unflip

log = logging.getLogger("sfop")


@dataclasses.dataclass(frozen=True)
class ContestSettings:
    """The thresholds of every decision of the contest (defaults: :mod:`sfop.constants`).

    margin : two hypotheses whose :attr:`sfop.score.MapScore.value` differ by at most
        this are alike in score; among those the shortest image edges win.
    apart : a distance on b (sqrt-area units) beyond which two maps of a point differ.
    share : two maps apart on more than this share of a's area are different maps.
    same_share : two contest candidates apart on at most this share after the
        schedule's first stage are one map (only the first goes on).
    suspect_dirichlet, suspect_coverage : a map above either score looks torn or
        folded (:meth:`Ranking.suspect`).
    descriptor_margin : a rival alike in score whose descriptor residual
        (:func:`sfop.score.descriptor_residual`) is above ``1 + descriptor_margin``
        times the winner's is no doubt (:meth:`Ranking.contender`).
    turned_descriptor : nor is the turned probe unless its residual is below
        ``turned_descriptor`` times the winner's.
    turned_stop : the turned probe stops after the schedule's first stage (on the
        contest's samples of a coarse-to-fine run) when its residual there is at
        least ``turned_stop`` times the winner's: it would not end below
        ``turned_descriptor`` times (:class:`Stopped`).
    scored_dirichlet : the best-scored candidate refined beside the best-ranked ones
        (:func:`sfop.init.to_refine`) leaves the contest when its map's Dirichlet ratio
        is above this: picked against the ranking, it must be near-isometric.
    recombine_dirichlet : part recombination (:func:`sfop.recombine.recombine`) is
        searched when the winner's Dirichlet ratio is above this.
    """

    margin: float = UNSURE_MARGIN
    apart: float = UNSURE_APART
    share: float = UNSURE_SHARE
    same_share: float = SAME_SHARE
    suspect_dirichlet: float = SUSPECT_DIRICHLET
    suspect_coverage: float = SUSPECT_COVERAGE
    descriptor_margin: float = DESCRIPTOR_MARGIN
    turned_descriptor: float = TURNED_DESCRIPTOR
    turned_stop: float = TURNED_STOP
    scored_dirichlet: float = SCORED_DIRICHLET
    recombine_dirichlet: float = RECOMBINE_DIRICHLET

    def suspect(self, h):
        """Hypothesis h is flipped, torn or does not cover b: worth matching in the other
        direction too, and worth a doubt."""
        q = h.quality
        return h.flipped or q.dirichlet > self.suspect_dirichlet or q.coverage > self.suspect_coverage


@dataclasses.dataclass
class Hypothesis:
    """One refined candidate of the contest, and its scores.

    direction : "a->b", or "b->a" (a b -> a candidate started a -> b from its
        transposed functional map). k0, orientation : the candidate's settings.
    flipped : the final map reverses orientation: its functional map does
        (:func:`sfop.init.orientation_ratio` > 1/2) and so does the point map on more
        than half of a's area (``mirrored``, :func:`sfop.symmetry.orientation_field`).
    quality : :class:`sfop.score.MapScore` of the final map (its ``value``: lower is better).
    stretch : :func:`sfop.symmetry.map_stretch` of the final map: the tie-breaker
        between hypotheses alike in score (:attr:`Ranking.winner`).
    p2p, C : the final map (working mesh of a) and its functional map.
    C0 : the initial functional map (a -> b convention). start : the point map the
        refinement started from (dense, or on the samples it was refined on).
    C_start : the functional map ``start`` was read from (a -> b convention).
    n_samples : the samples per shape it was refined on (0: every vertex).
    mirrored : share of a's area on which the final map reverses orientation.
    checkpoint : refined on the contest's samples of a coarse-to-fine run, the
        :class:`sfop.refine.Checkpoint` its refinement at the run's resolution resumes from.
    warm : there, its refinement's :class:`sfop.refine.Checkpoint` after the schedule's
        first stage (what candidates are compared by, :func:`same_map_test`).
    descriptor : :func:`sfop.score.descriptor_residual` of the final map.
    turned : it started from the best map of the others turned front to back
        (:func:`sfop.symmetry.turn_map`).
    misses : the landmarks its map sends away from their partners (more than the
        contest's ``apart``; :func:`sfop.landmarks.landmark_misses`), 0 without landmarks.
    parts : the share of a's area on which its start took another map's images
        (:mod:`sfop.recombine`; direction, k0 and orientation are then that map's);
        0 for a refined candidate.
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
    n_samples: int = 0
    mirrored: float = 0.0
    checkpoint: object = None
    warm: object = None
    descriptor: float = 0.0
    turned: bool = False
    misses: int = 0
    parts: float = 0.0


@dataclasses.dataclass
class Merged:
    """A candidate of the contest not refined beyond the schedule's first stage: its map
    was then the same as hypothesis ``same_as``'s (an index in ``MatchResult.hypotheses``)."""

    direction: str
    k0: int
    orientation: float
    same_as: int
    turned: bool = False


@dataclasses.dataclass
class Stopped:
    """The turned probe, stopped after the schedule's first stage: its descriptor
    residual there (on the contest's samples), ``descriptor``, was ``ratio`` times the
    winner's, at least :attr:`ContestSettings.turned_stop`, so it could not end a doubt."""

    direction: str
    k0: int
    orientation: float
    descriptor: float
    ratio: float
    turned: bool = True


class Ranking:
    """Every decision over one list of hypotheses of a pair, by one rule.

    The order (:meth:`key`): fewest landmarks missed first (with landmarks), then
    orientation kept, then the lowest score value.
    The winner is the first in that order, except that among the hypotheses of its
    orientation alike in score (within ``settings.margin``), where the scores cannot
    tell them apart, the one with the shortest image edges (``stretch``) wins: the
    stretch depends on the two meshings, but all hypotheses of a pair share them,
    and a collapsed map never ties (its coverage defect is far above).
    """

    def __init__(self, hypotheses, spec_a, spec_b, settings=None):
        self.hypotheses = list(hypotheses)
        self.spec_a, self.spec_b = spec_a, spec_b
        self.settings = settings or ContestSettings()

    @staticmethod
    def key(h):
        """Sort key: fewest landmarks missed, orientation kept, then the lowest score value."""
        return (h.misses, h.flipped, h.quality.value)

    def suspect(self, h):
        """:meth:`ContestSettings.suspect`."""
        return self.settings.suspect(h)

    def within(self, h, g):
        """The two score values differ by at most the margin."""
        return abs(h.quality.value - g.quality.value) <= self.settings.margin

    def alike(self, h, g):
        """The same landmarks missed, the same orientation and scores within the margin."""
        return h.misses == g.misses and h.flipped == g.flipped and self.within(h, g)

    def apart_share(self, h, g):
        """Share of a's area that h and g send more than ``settings.apart`` apart on b."""
        return apart_area(h.p2p, g.p2p, self.spec_a.mass, self.spec_b.vertices, self.settings.apart)

    def different(self, h, g):
        """h and g are different maps: apart on more than ``settings.share`` of a."""
        return self.apart_share(h, g) > self.settings.share

    @functools.cached_property
    def winner(self):
        """The winning :class:`Hypothesis` (see the class docstring); a turned one
        (a probe for doubt: :meth:`contender`) wins only as :meth:`supported_turn`."""
        pool = [h for h in self.hypotheses if not h.turned] or self.hypotheses
        best = min(pool, key=self.key)  # the first of equal keys
        best = min((h for h in pool if self.alike(h, best)), key=lambda h: h.stretch)
        return self.supported_turn(best) or best

    def supported_turn(self, best):
        """The turned probe, when it wins over ``best``: it is a :meth:`contender` of
        ``best`` (the scores cannot tell a body from its front/back turn), another
        start reached its map (a hypothesis not :meth:`different` from it) and no
        other start reached ``best``'s. Two starts against one decide the tie
        (FAUST_remeshed dense 081 -> qes 092: the best-scored candidate, error 43, was
        the turn of k0 = 40's map, error 4.1, which its turned probe joined, 1.5).
        None otherwise."""
        if best.turned:
            return None
        others = [g for g in self.hypotheses if g is not best and not g.turned and not g.flipped]
        if any(not self.different(g, best) for g in others):
            return None
        return next(
            (
                t
                for t in self.hypotheses
                if t.turned and self.contender(t, best) and any(not self.different(g, t) for g in others)
            ),
            None,
        )

    @property
    def winner_index(self):
        w = self.winner
        return next(i for i, h in enumerate(self.hypotheses) if h is w)

    def distinct(self, h, of):
        """h is a different orientation-preserving map than ``of`` whose descriptors
        it does not clearly move more: its descriptor residual is at most
        ``1 + settings.descriptor_margin`` times of's (the turned probe's: below
        ``settings.turned_descriptor`` times, as a body turned front to back scores
        like the right map but moves the local features); with landmarks, it misses
        no more of them."""
        s = self.settings
        keeps = (
            h.descriptor < s.turned_descriptor * of.descriptor
            if h.turned
            else h.descriptor <= (1 + s.descriptor_margin) * of.descriptor
        )
        return h is not of and not h.flipped and h.misses <= of.misses and keeps and self.different(h, of)

    def contender(self, h, of):
        """h scores at most the margin worse than ``of`` and is :meth:`distinct` from it:
        the scores cannot tell them apart, or prefer a map that did not win (a turned one)."""
        return h.quality.value <= of.quality.value + self.settings.margin and self.distinct(h, of)

    def rivals(self, of):
        """Indices of the other hypotheses, turned ones aside, that are :meth:`contender` of ``of``."""
        return [i for i, h in enumerate(self.hypotheses) if not h.turned and self.contender(h, of)]

    def doubts(self, winner=None, rivals_only=False):
        """Why the winner (``winner``, or :attr:`winner`) may be wrong: sentences, [] when none.

        - every hypothesis reverses orientation;
        - the winner is :meth:`suspect` (torn, or not covering b);
        - an orientation-preserving hypothesis scores at most the margin worse, is a
          different map and keeps the descriptors about as well (:meth:`contender`):
          two maps the scores cannot tell apart (or the turned probe scores better).
        With ``rivals_only`` the last only (the winner's own scores judged elsewhere).
        """
        if not self.hypotheses:
            return []
        best = winner or self.winner
        q, s = best.quality, self.settings
        out = []
        if not rivals_only and best.flipped:
            out.append("every hypothesis reverses orientation (a mirrored map?)")
        elif not rivals_only and self.suspect(best):
            out.append(
                f"the best map looks torn or folded: Dirichlet ratio {q.dirichlet:.3f} "
                f"(limit {s.suspect_dirichlet}), coverage defect {q.coverage:.3f} "
                f"(limit {s.suspect_coverage})"
            )
        if best.turned:
            # it won as supported_turn: the map it was turned from scored as well
            h = next(
                (
                    h
                    for h in sorted(self.hypotheses, key=self.key)
                    if not h.turned and not h.flipped and self.within(h, best) and self.different(h, best)
                ),
                None,
            )
            if h is not None:
                out.append(
                    f"the map turned front to back from {h.direction} k0={h.k0} wins, as another start "
                    f"reached it, but that map scores as well: {h.quality.value:.3f} against the "
                    f"winner's {q.value:.3f} (descriptor residual {h.descriptor:.3f} against "
                    f"{best.descriptor:.3f}), apart from it on {100 * self.apart_share(h, best):.0f}% "
                    "of the source's area"
                )
            return out
        for h in sorted((h for h in self.hypotheses if h is not best), key=self.key):
            if self.contender(h, best):
                what = (
                    "the map turned front to back (about the source's longest axis) scores as well"
                    if h.turned
                    else f"two different maps score alike: {h.direction} k0={h.k0}"
                )
                out.append(
                    f"{what}: {h.quality.value:.3f} against the winner's {q.value:.3f} (descriptor "
                    f"residual {h.descriptor:.3f} against {best.descriptor:.3f}), apart from it on "
                    f"{100 * self.apart_share(h, best):.0f}% of the source's area"
                )
                break
        return out

    def gap(self, winner=None):
        """How much worse the nearest rival of the winner scores: the least
        :attr:`sfop.score.MapScore.value` difference to a :meth:`distinct` hypothesis;
        None when there is none."""
        best = winner or self.winner
        gaps = [h.quality.value - best.quality.value for h in self.hypotheses if self.distinct(h, best)]
        return min(gaps) if gaps else None


@dataclasses.dataclass(frozen=True)
class Confidence:
    """How far the returned map is from every reason for doubt, 0 (doubted) to 1.

    ``value`` is the least of three margins, each 1 when clear and 0 at its limit:
    the Dirichlet ratio below ``suspect_dirichlet`` (1 for an isometry), the
    coverage defect below ``suspect_coverage`` (0 for an area-preserving map), and
    the ``gap`` to the nearest different orientation-preserving rival beyond the
    contest's margin (1 from twice the margin, or with no rival); 0 for a map that
    reverses orientation. ``level``: "high" (value >= 0.5), "medium" (> 0) or
    "low" (0: the map is :attr:`sfop.result.MatchResult.unsure`).
    """

    value: float
    level: str
    dirichlet: float
    coverage: float
    gap: float = None
    flipped: bool = False

    @classmethod
    def of(cls, winner, gap, settings, doubted=False):
        """The confidence in ``winner`` (a :class:`Hypothesis`) with rival ``gap``
        (:meth:`Ranking.gap`, None: no rival); ``doubted``: the contest has doubts."""
        q, s = winner.quality, settings

        def clear(x, lo, hi):
            return float(np.clip((hi - x) / (hi - lo), 0.0, 1.0))

        parts = [clear(q.dirichlet, 1.0, s.suspect_dirichlet), clear(q.coverage, 0.0, s.suspect_coverage)]
        if gap is not None:
            parts.append(clear(-gap, -2 * s.margin, -s.margin))
        value = 0.0 if winner.flipped or doubted else round(min(parts), 3)
        level = "high" if value >= 0.5 else "medium" if value > 0 else "low"
        return cls(
            value=value,
            level=level,
            dirichlet=round(q.dirichlet, 4),
            coverage=round(q.coverage, 4),
            gap=None if gap is None else round(gap, 4),
            flipped=bool(winner.flipped),
        )

    def report(self):
        """A JSON-ready dict of the fields."""
        return dataclasses.asdict(self)


def apart_mask(p, q, Vb, apart):
    """(len(p),) bool: the entries that the maps p and q send more than ``apart`` apart
    on b (vertices ``Vb``)."""
    return np.linalg.norm(Vb[p] - Vb[q], axis=1) > apart


def apart_area(p, q, area, Vb, apart):
    """The area (``area``: per entry of the maps p and q) that p and q send more than
    ``apart`` apart on b (vertices ``Vb``)."""
    return float(area[apart_mask(p, q, Vb, apart)].sum())


class Resolution(enum.Enum):
    """Where a refinement of a :class:`Run` runs."""

    MATCH = "match"  # the match's resolution: every vertex, or the match's samples
    CONTEST = "contest"  # the contest's fewer samples (the coarse part of coarse to fine)


@dataclasses.dataclass
class Run:
    """What every refinement of one :func:`sfop.match` call shares.

    pairs : the match's :class:`sfop.sampling.SamplePairs`, None to refine at every vertex.
    landmarks : the pair's :class:`sfop.landmarks.Landmarks` on the working meshes (None:
        none); the samples include them.
    contest_pairs : the contest's fewer sample pairs, None when the contest runs at the
        match's resolution.
    coarse_to_fine : refinements at the match's resolution run their steps below the
        schedule's largest size on the contest's samples (when there are any).
    masks : the steps' SFOP masks, shared by every refinement (see :func:`sfop.refine.refine`).
    merged : the contest's :class:`Merged` candidates.
    stopped : the turned probe when it stopped after the first stage (:class:`Stopped`).
    ranked : the candidates of :func:`sfop.init.rank_initial_maps` of each direction the
        contest ranked ("a->b", "b->a"), best first.
    """

    schedule: object
    nn_method: str
    unflip: bool
    timings: object
    settings: ContestSettings
    pairs: tuple = None
    contest_pairs: tuple = None
    coarse_to_fine: bool = True
    masks: dict = dataclasses.field(default_factory=dict)
    merged: list = dataclasses.field(default_factory=list)
    stopped: list = dataclasses.field(default_factory=list)
    landmarks: object = None
    ranked: dict = dataclasses.field(default_factory=dict)

    def level(self, res):
        """``res``, or MATCH where the contest has no samples of its own."""
        return res if self.contest_pairs is not None else Resolution.MATCH

    def pairs_at(self, res):
        """The :class:`sfop.sampling.SamplePairs` of a resolution (None: every vertex)."""
        return self.contest_pairs if self.level(res) is Resolution.CONTEST else self.pairs

    @property
    def coarse(self):
        """The coarse part of a refinement at the match's resolution (None: none)."""
        return self.contest_pairs if self.coarse_to_fine else None


def refine_map(sa, sb, p2p, run, res=Resolution.MATCH, flips=True, checkpoint=None, resume=None):
    """Refine ``p2p`` with the run's schedule at resolution ``res``, then, with ``flips``,
    correct partial flips (:func:`sfop.symmetry.unflip`): (dense p2p, C).
    ``checkpoint``, ``resume``: as in :func:`sfop.refine.refine`. The run's landmarks
    are kept by every step (``anchors``); a flip correction that would send more of
    them away from their partners is not taken."""
    res = run.level(res)
    pairs = run.pairs_at(res)
    coarse = run.coarse if res is Resolution.MATCH else None
    with run.timings.stage("refine"):
        p2p, C = refine(
            p2p,
            sa.spectrum,
            sb.spectrum,
            run.schedule,
            nn_method=run.nn_method,
            pairs=pairs,
            coarse=coarse,
            checkpoint=checkpoint,
            resume=resume,
            masks=run.masks,
            anchors=run.landmarks,
        )
    if run.unflip and flips:
        # at every vertex, the flip candidates are refined and measured on the contest's
        # samples; only the kept one at every vertex
        trials = run.contest_pairs if pairs is None else None
        before = p2p, C
        with run.timings.stage("unflip"):
            p2p, C = unflip(
                sa,
                sb,
                p2p,
                C,
                run.schedule,
                nn_method=run.nn_method,
                pairs=pairs,
                coarse=coarse,
                trial_pairs=trials,
                masks=run.masks,
            )
        if run.landmarks is not None:
            miss = [
                landmark_misses(sa.spectrum, sb.spectrum, c, run.landmarks, run.settings.apart, run.nn_method)
                for _, c in (before, (p2p, C))
            ]
            p2p, C = before if miss[1] > miss[0] else (np.array(p2p, dtype=np.int64), C)
            p2p[run.landmarks.a] = run.landmarks.b
    return p2p, C


def contest(sa, sb, init, run):
    """Refine the best-ranked initial maps of one or both directions; return the hypotheses.

    The ``init.refined`` best candidates of :func:`sfop.init.rank_initial_maps` for
    a -> b (with ``init.scored``, and the best-scored, :func:`sfop.init.to_refine`,
    which stays only when its map is near-isometric: ``settings.scored_dirichlet``)
    and, depending on ``init.directions``, for b -> a (each turned into a map
    a -> b through its transposed functional map) are each refined a -> b at the
    contest's resolution. "both" always matches in the two directions, "forward"
    never in the reverse one, "auto" (default) only when the best a -> b map is
    :meth:`Ranking.suspect`. A map that sends a part of a to the wrong place tears it
    from its neighbours (more Dirichlet energy), and one that folds a onto part of b
    leaves the rest of b uncovered: the :class:`Ranking` picks among them. With
    ``init.turned``, the best of them composed with a's half turn about its longest
    axis (:func:`sfop.symmetry.turn_map`) is refined too, as a probe: a body matched
    front to back scores like the right map, so the turned map wins only when two
    starts decide the tie (:meth:`Ranking.supported_turn`), but when it scores as
    well and keeps the descriptors as well it is a doubt
    (:meth:`Ranking.contender`); one that moves them far more after the schedule's
    first stage stops there (:class:`Stopped`, in ``run.stopped``).

    On the contest's samples of a coarse-to-fine run, each candidate runs the
    schedule's first stage first; one whose map is then the same as an earlier
    hypothesis's (:func:`same_map_test`) stops there and is recorded in
    ``run.merged``: the contest would refine one map twice.
    """
    Qa, Qb = orientation_operators(sa, sb, init)
    hypotheses = []
    same_map = same_map_test(sa, sb, run)
    on = run.pairs_at(Resolution.CONTEST)

    def compete(C_start, C0, **fields):
        """Refine one candidate (from its functional map a -> b) into ``hypotheses``."""
        with run.timings.stage("init"):
            start = point_map(C_start, sa, sb, on, run.nn_method)
        warm = None
        if same_map is not None:
            # the schedule's first stage, then on only for a map not yet in the contest
            warm = Checkpoint()
            with run.timings.stage("refine"):
                refine(
                    start,
                    sa.spectrum,
                    sb.spectrum,
                    run.schedule,
                    nn_method=run.nn_method,
                    pairs=on,
                    checkpoint=warm,
                    masks=run.masks,
                    stop_after=1,
                    anchors=run.landmarks,
                )
            twin = next((i for i, g in enumerate(hypotheses) if same_map(g.warm.cur, warm.cur)), None)
            if twin is None and fields.get("turned") and turned_stops(warm.cur, fields):
                return
            if twin is not None:
                run.merged.append(Merged(**fields, same_as=twin))
                log.info(
                    "candidate %s k0=%d orientation=%g%s: the same map as hypothesis %d after the "
                    "first stage",
                    fields["direction"],
                    fields["k0"],
                    fields["orientation"],
                    " turned" if fields.get("turned") else "",
                    twin,
                )
                return
        h = hypothesis(
            sa,
            sb,
            start,
            run,
            Resolution.CONTEST,
            Qa,
            Qb,
            resume=warm,
            warm=warm,
            C0=C0,
            C_start=C_start,
            **fields,
        )
        hypotheses.append(h)

    def turned_stops(cur, fields):
        """The turned probe's samples map ``cur`` after the first stage moves the
        descriptors ``turned_stop`` times as much as the winner's map (then recorded)."""
        best = Ranking(hypotheses, sa.spectrum, sb.spectrum, run.settings).winner
        res = descriptor_residual(sa, sb, cur, samples=on[0], area=same_map.area)
        ratio = res / max(best.descriptor, 1e-12)
        if ratio < run.settings.turned_stop:
            return False
        run.stopped.append(
            Stopped(fields["direction"], fields["k0"], fields["orientation"], round(res, 4), round(ratio, 2))
        )
        log.info(
            "the turned probe stops after the first stage: descriptor residual %.3f, %.1fx the winner's",
            res,
            ratio,
        )
        return True

    for reverse in (0, 1):
        if reverse:
            best = Ranking(hypotheses, sa.spectrum, sb.spectrum, run.settings).winner
            if init.directions == "forward" or (init.directions == "auto" and not run.settings.suspect(best)):
                break
        ranked = ranked_candidates(sa, sb, init, run, reverse)
        # the best-scored candidate too, a -> b only: b -> a, searched because a -> b's
        # best map is suspect, it was the body turned front to back (FAUST_r 082, 085 ->
        # 094: Dirichlet ratios 1.02-1.03, errors 55)
        picks = to_refine(ranked, init.refined, init.scored and not reverse, run.settings.margin)
        for i, r in enumerate(picks):
            n = len(hypotheses)
            # a b -> a hypothesis starts a -> b from its transposed functional map
            # (for a near-isometry, the inverse map's)
            compete(
                r.C.T if reverse else r.C,
                r.C0.T if reverse else r.C0,
                direction="b->a" if reverse else "a->b",
                k0=r.k0,
                orientation=r.orientation,
            )
            if i >= init.refined and len(hypotheses) > n:
                q = hypotheses[-1].quality
                if q.dirichlet > run.settings.scored_dirichlet:
                    hypotheses.pop()
                    log.info(
                        "the best-scored candidate k0=%d orientation=%g leaves the contest: "
                        "Dirichlet ratio %.3f, above %.3f",
                        r.k0,
                        r.orientation,
                        q.dirichlet,
                        run.settings.scored_dirichlet,
                    )
    if init.turned and hypotheses:
        best = Ranking(hypotheses, sa.spectrum, sb.spectrum, run.settings).winner
        with run.timings.stage("init"):
            turned = best.p2p[shape_turn(sa)]
            k0 = best.C_start.shape[0]
            C = fmap_from_pointmap(turned, sa.spectrum.evecs, sa.spectrum.mass, sb.spectrum.evecs, k0, k0)
        compete(C, best.C0, direction=best.direction, k0=best.k0, orientation=best.orientation, turned=True)
    return hypotheses


def ranked_candidates(sa, sb, init, run, reverse=False):
    """The candidates of :func:`sfop.init.rank_initial_maps` for a -> b (b -> a with
    ``reverse``, the landmarks swapped), best first; ranked once per match and kept in
    ``run.ranked``."""
    direction = "b->a" if reverse else "a->b"
    if direction not in run.ranked:
        X, Y = (sb, sa) if reverse else (sa, sb)
        lm = run.landmarks
        with run.timings.stage("init"):
            run.ranked[direction] = rank_initial_maps(
                X,
                Y,
                init.candidates,
                init.descriptor_step,
                init.weights,
                nn_method=run.nn_method,
                landmarks=None if lm is None else lm.swapped() if reverse else lm,
            )
    return run.ranked[direction]


def same_map_test(sa, sb, run):
    """For a contest on its own samples, with a schedule whose first stage stays below
    its largest size (the part coarse to fine runs on those samples): a test of
    whether two maps of the contest's samples of a are the same map, apart
    (``settings.apart``) on at most ``settings.same_share`` of a's area (each sample
    standing for the area nearest to it, :class:`SameMap`); else None."""
    stages, k = run.schedule.stages, min(sa.spectrum.k, sb.spectrum.k)
    if run.coarse is None or len(stages) < 2:
        return None
    if max(min(sz, k) for sz in stages[0].sizes) >= min(run.schedule.k_max, k):
        return None
    return SameMap(sample_area(sa.spectrum, run.contest_pairs[0]), sb.spectrum.vertices, run.settings)


@dataclasses.dataclass(frozen=True)
class SameMap:
    """:func:`same_map_test`'s test: called with two maps of the contest's samples of a.
    area : (m,) the area of a nearest to each sample. Vb : b's vertices."""

    area: np.ndarray
    Vb: np.ndarray
    settings: ContestSettings

    def __call__(self, p, q):
        s = self.settings
        return apart_area(p, q, self.area, self.Vb, s.apart) <= s.same_share


def orientation_operators(sa, sb, init):
    """(Qa, Qb): the orientation operators that tell a flipped hypothesis (memoised per shape)."""
    k0_max = min(max(c.k for c in init.candidates), sa.spectrum.k, sb.spectrum.k)
    return fmap_operators(sa, k0_max, init.descriptor_step).Q, fmap_operators(
        sb, k0_max, init.descriptor_step
    ).Q


def hypothesis(sa, sb, start, run, res, Qa, Qb, resume=None, settled=False, **fields):
    """Refine ``start`` at resolution ``res`` (:func:`refine_map`) and score it: a :class:`Hypothesis`.

    Partial flips are corrected at the match's resolution only (on the contest's
    samples a correction that would take densely often does not), and for the
    turned probe only when it is refined again (``settled``: it won the contest). On the contest's
    samples of a coarse-to-fine run, the refinement's :class:`sfop.refine.Checkpoint`
    is kept; ``resume``: one to go on from (at the match's resolution, or on the
    contest's samples after the first stage).
    """
    res = run.level(res)
    keep = Checkpoint() if run.coarse is not None and res is Resolution.CONTEST else None
    # the turned probe is scored as it lands: a flip correction would only cost time
    flips = res is Resolution.MATCH and (settled or not fields.get("turned"))
    p2p, C = refine_map(sa, sb, start, run, res, flips=flips, checkpoint=keep, resume=resume)
    # reversed by its functional map and on most of a's area: a map right but for a
    # mirrored hand or head can reverse the low frequencies of C (FAUST_r 087 -> 094)
    mirrored = flip_region(orientation_field(sa.spectrum, sb.spectrum, p2p), sa.spectrum.mass)[1]
    pairs = run.pairs_at(res)
    h = Hypothesis(
        flipped=orientation_ratio(C, Qa, Qb) > 0.5 and mirrored > 0.5,
        mirrored=mirrored,
        quality=map_score(sa.spectrum, sb.spectrum, p2p),
        misses=landmark_misses(sa.spectrum, sb.spectrum, C, run.landmarks, run.settings.apart, run.nn_method),
        stretch=map_stretch(sa.spectrum, sb.spectrum, p2p),
        descriptor=descriptor_residual(sa, sb, p2p),
        p2p=p2p,
        C=C,
        start=start,
        n_samples=0 if pairs is None else len(pairs[0]),
        checkpoint=keep if keep is not None and keep.C is not None else None,
        **fields,
    )
    log.info(
        "hypothesis %s k0=%d orientation=%g%s%s: %s, Dirichlet ratio %.3f, coverage defect %.3f, "
        "descriptor residual %.3f",
        h.direction,
        h.k0,
        h.orientation,
        " turned" if h.turned else "",
        f" on {h.n_samples} samples" if h.n_samples and res is Resolution.CONTEST else "",
        "flipped" if h.flipped else "orientation kept",
        h.quality.dirichlet,
        h.quality.coverage,
        h.descriptor,
    )
    return h


# what a hypothesis refined again keeps of the one it replaces
AGAIN_FIELDS = ("direction", "k0", "orientation", "C0", "C_start", "warm", "turned")


def settle(sa, sb, hypotheses, run, init):
    """After a contest on its own samples: refine its hypotheses again at the match's
    resolution, the contest's winner and its :meth:`Ranking.rivals` first, then the
    others best first, until the best of those refined again is not suspect.
    Returns the list with those replaced and the index of the winner among them."""
    Qa, Qb = orientation_operators(sa, sb, init)
    out, done = list(hypotheses), []
    ranking = Ranking(hypotheses, sa.spectrum, sb.spectrum, run.settings)
    # the contest's winner and its rivals first: the tie between them is broken at full resolution
    i_first = ranking.winner_index
    close = ranking.rivals(hypotheses[i_first])
    rest = sorted(
        (i for i in range(len(hypotheses)) if i != i_first and i not in close and not hypotheses[i].turned),
        key=lambda i: Ranking.key(hypotheses[i]),
    )
    order = [i_first] + close + rest
    best = _refine_again(sa, sb, out, done, order, len(close), run, Qa, Qb)
    if run.settings.suspect(best) and run.coarse is not None:
        # coarse to fine is trusted with maps that look right; a torn or flipped best
        # is refined again at full resolution throughout (FAUST_r 080 -> 094: 16.1
        # coarse to fine, 1.70 dense, from the same start), and each hypothesis keeps the
        # better scored of its two refinements (088 -> 094: coarse to fine 5.15, value
        # 1.321; throughout 16.22, value 1.438)
        dense = dataclasses.replace(run, coarse_to_fine=False)
        best = _refine_again(sa, sb, out, done, order, len(close), dense, Qa, Qb, better=True)
    return out, next(j for j in done if out[j] is best)


def judge_probes(sa, sb, final, hypotheses, run, init):
    """``final`` (the hypotheses after :func:`settle`) with the turned probes that were not
    refined again (still ``hypotheses[i]``) refined again at the match's resolution,
    without flip correction (a probe only judges), so that the doubt compares the winner
    with its turn at one resolution: on the contest's samples a turned map can score far
    worse than it does at every vertex (FAUST_a 098 -> 099: 0.12 worse on 2,000 samples,
    0.090 better at every vertex, and right). The winner is chosen before: a probe that
    scores better is a doubt (:meth:`Ranking.contender`), not the winner (FAUST_a: 098 ->
    099 would go 34.1 -> 2.2, 084 -> 096 2.3 -> 58.1, both at a descriptor residual
    1.10-1.15 times the winner's)."""
    Qa, Qb = orientation_operators(sa, sb, init)
    out = list(final)
    for i, h in enumerate(hypotheses):
        if h.turned and out[i] is h:
            out[i] = _again(sa, sb, h, None, run, Qa, Qb, settled=False)
    return out


def _again(sa, sb, h, start, run, Qa, Qb, settled=True):
    """Hypothesis ``h`` refined again at the match's resolution from ``start`` (None: read
    from its start's functional map), going on from its contest refinement when coarse
    to fine (its steps below the largest size are those of the coarse part)."""
    if start is None:
        with run.timings.stage("init"):
            start = point_map(h.C_start, sa, sb, run.pairs, run.nn_method)
    fields = {f: getattr(h, f) for f in AGAIN_FIELDS}
    resume = h.checkpoint if run.coarse is not None else None
    return hypothesis(sa, sb, start, run, Resolution.MATCH, Qa, Qb, resume=resume, settled=settled, **fields)


def _refine_again(sa, sb, out, done, order, n_first, run, Qa, Qb, better=False):
    """Refine ``out[i]`` again at the match's resolution for i in ``order`` (the first
    ``n_first + 1`` in any case), until the best of ``done`` is not suspect; ``out``
    and ``done`` (indices refined again) are updated in place; with ``better``, a
    hypothesis refined again before keeps that refinement unless the new one ranks
    before it (:meth:`Ranking.key`). A hypothesis whose map is the same as that of one
    refined before it in this pass (apart on at most ``settings.same_share`` of a's
    area, as the contest's candidates are merged) is not refined again: from one map
    the two refinements end at one map. Returns the best of ``done``."""
    s = run.settings
    taken = []  # the maps refined in this pass, as they were before
    for n, i in enumerate(order):
        h = out[i]
        twin = next(
            (
                j
                for j, p in taken
                if apart_area(h.p2p, p, sa.spectrum.mass, sb.spectrum.vertices, s.apart) <= s.same_share
            ),
            None,
        )
        if twin is not None:
            log.info(
                "hypothesis %d: the same map as hypothesis %d, refined again; not refined again", i, twin
            )
            continue
        taken.append((i, h.p2p))
        # refined again before (coarse to fine): the same start at this resolution
        new = _again(sa, sb, h, h.start if i in done else None, run, Qa, Qb)
        if not (better and i in done and Ranking.key(new) >= Ranking.key(h)):
            out[i] = new
        if i not in done:
            done.append(i)
        best = Ranking([out[j] for j in done], sa.spectrum, sb.spectrum, run.settings).winner
        if n >= n_first and not run.settings.suspect(best):
            break
    return best
