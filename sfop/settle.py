"""The settle loop: every hypothesis is refined by one function at one of two resolutions.

The refinements run at one of two resolutions (:class:`Resolution`): the match's own
(every vertex, or its samples), or the contest's fewer samples, where every start of
the contest is refined first when a :class:`Run` has them, coarse to fine, with the
partial flips corrected at the match's resolution (:func:`refine_map`,
:func:`hypothesis`); the best (and its close rivals) are then refined again at the
match's resolution (:func:`settle`), throughout when the best still looks torn, and
the turned probes too, so that every score of the final ranking is taken at one
resolution (:func:`judge_probes`).
"""

import dataclasses
import enum
import logging

import numpy as np

from .init import fmap_operators, orientation_ratio, point_map
from .landmarks import landmark_misses
from .ranking import ContestSettings, Hypothesis, Ranking, apart_area
from .refine import Checkpoint, refine
from .score import descriptor_residual, map_score
from .symmetry import flip_region, map_stretch, orientation_field, unflip

log = logging.getLogger("sfop")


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

    def refine(self, sa, sb, p2p, pairs, **kwargs):
        """:func:`sfop.refine.refine` of ``p2p`` on ``pairs`` with the run's schedule,
        search, masks and landmarks (``anchors``), timed as "refine"; ``kwargs``: its others."""
        with self.timings.stage("refine"):
            return refine(
                p2p,
                sa.spectrum,
                sb.spectrum,
                self.schedule,
                nn_method=self.nn_method,
                pairs=pairs,
                masks=self.masks,
                anchors=self.landmarks,
                **kwargs,
            )

    def anchored(self, anchors):
        """The run whose refinements keep ``anchors`` (:class:`sfop.landmarks.Landmarks`,
        a sparse start's set) as they keep given landmarks; the run itself for None."""
        return self if anchors is None else dataclasses.replace(self, landmarks=anchors)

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
    p2p, C = run.refine(sa, sb, p2p, pairs, coarse=coarse, checkpoint=checkpoint, resume=resume)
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
    p2p, C = refine_map(
        sa, sb, start, run.anchored(fields.get("anchors")), res, flips=flips, checkpoint=keep, resume=resume
    )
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
AGAIN_FIELDS = ("direction", "k0", "orientation", "C0", "C_start", "warm", "turned", "source", "anchors")


def settle(sa, sb, hypotheses, run, init):
    """After a contest on its own samples: refine its hypotheses again at the match's
    resolution, the contest's winner and its :meth:`Ranking.rivals` first, then the
    others best first, until the best of those refined again is not suspect; if it
    still is, the winner and its rivals again throughout. Returns the list with those
    replaced and the index of the winner among them."""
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
        # 1.321; throughout 16.22, value 1.438). Only the winner and its rivals: the
        # others are left to the starts made from a torn winner (sfop.starts), which
        # mend it more cheaply (FAUST_r 080 -> 097: the others refined throughout cost
        # 5.6 s of 13.2 and none won, the same map; 080 -> 094 1.71 -> 1.23)
        dense = dataclasses.replace(run, coarse_to_fine=False)
        first = order[: len(close) + 1]
        best = _refine_again(sa, sb, out, done, first, len(close), dense, Qa, Qb, better=True)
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
