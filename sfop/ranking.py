"""The one rule of the hypothesis contest: which map wins, which are alike, which doubt.

A :class:`Hypothesis` is one start (:mod:`sfop.starts`) refined with the schedule and
scored (:mod:`sfop.score`). :class:`Ranking` holds every decision taken over a list of
them, by one rule with the thresholds of :class:`ContestSettings`: the winner, whether
two are alike in score, whether they are different maps, whether one is suspect or
mends the winner's tears, and the doubts reported to the user; :class:`Confidence`
turns them into one value.
"""

import dataclasses
import functools

import numpy as np

from .constants import (
    DESCRIPTOR_MARGIN,
    RECOMBINE_DIRICHLET,
    SAME_SHARE,
    SCORED_DIRICHLET,
    SPARSE_DIRICHLET,
    SUSPECT_COVERAGE,
    SUSPECT_DIRICHLET,
    TURNED_DESCRIPTOR,
    TURNED_STOP,
    UNSURE_APART,
    UNSURE_MARGIN,
    UNSURE_SHARE,
)
from .score import MapScore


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
    sparse_dirichlet : the sparse starts (:func:`sfop.starts.sparse`) are asked for when
        the best map so far has a Dirichlet ratio above this (torn everywhere).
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
    sparse_dirichlet: float = SPARSE_DIRICHLET

    def suspect(self, h):
        """Hypothesis h is flipped, torn or does not cover b: worth matching in the other
        direction too, and worth a doubt."""
        q = h.quality
        return h.flipped or q.dirichlet > self.suspect_dirichlet or q.coverage > self.suspect_coverage

    def mends(self, h, winner):
        """h, a start made from a torn ``winner`` (parts of other maps, or its torn parts
        placed again), wins over it: no more landmarks missed, orientation kept as well,
        better by more than the margin and no longer suspect (a map that still looks torn
        is another wrong map: FAUST_remeshed qes 099 -> FAUST_r 094, arms swapped, 14.98;
        composite 16.68 at 1.201)."""
        return (
            (h.misses, h.flipped) <= (winner.misses, winner.flipped)
            and h.quality.value < winner.quality.value - self.margin
            and not self.suspect(h)
        )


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
    source : the kind of start it came from: "descriptors" (a candidate of the
        descriptor energy) or "sparse" (a consistent set of the shapes' tips,
        :func:`sfop.starts.sparse`); a start made from another hypothesis keeps its source.
    anchors : the :class:`sfop.landmarks.Landmarks` every refinement of it keeps (a
        sparse start's set of tips, as given landmarks are kept); None for the others.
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
    source: str = "descriptors"
    anchors: object = None


@dataclasses.dataclass
class Merged:
    """A candidate of the contest not refined beyond the schedule's first stage: its map
    was then the same as hypothesis ``same_as``'s (an index in ``MatchResult.hypotheses``)."""

    direction: str
    k0: int
    orientation: float
    same_as: int
    turned: bool = False
    source: str = "descriptors"

    @classmethod
    def of(cls, fields, same_as):
        """The record of a start's ``fields`` (those of :class:`Hypothesis`) merged into ``same_as``."""
        names = ("direction", "k0", "orientation", "turned", "source")
        return cls(same_as=same_as, **{f: fields[f] for f in names if f in fields})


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
    Sparse hypotheses that tie with a different one (:meth:`undecided`) do not compete.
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
        pool = [h for h in pool if not self.undecided(h)] or pool
        best = min(pool, key=self.key)  # the first of equal keys
        best = min((h for h in pool if self.alike(h, best)), key=lambda h: h.stretch)
        return self.supported_turn(best) or best

    def undecided(self, h):
        """h is a sparse hypothesis (:func:`sfop.starts.sparse`) that another, different
        sparse hypothesis keeping orientation scores as well as or better than (within
        the margin): the sets of a body's tips tie on distances left against right and
        front against back, and where their maps tie on scores too, the tips gave no
        evidence. Such a hypothesis does not win (FAUST_r 080 -> 097: the right map 1.205
        and its front/back turn 1.204, error 53.6; the descriptor starts, mended, 2.88)."""
        if h.source != "sparse":
            return False
        return any(
            g is not h
            and g.source == "sparse"
            and not g.turned
            and not g.flipped
            and g.misses <= h.misses
            and g.quality.value <= h.quality.value + self.settings.margin
            and self.different(g, h)
            for g in self.hypotheses
        )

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
