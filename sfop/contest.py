"""Step 4c: the hypothesis contest. Every start is refined one way and ranked by one rule.

The hypothesis space is the starts of :mod:`sfop.starts`' generators. The contest asks
each generator of ``CONTEST_STARTS`` for its starts given what it has seen so far and
refines them on the contest's samples (:func:`contest`); the settle loop refines the
best and its close rivals at the match's resolution (:func:`sfop.settle.settle`); then
each generator of ``MATCH_STARTS`` is asked in turn, its starts refined at the match's
resolution, a start that mends a torn winner winning (:func:`extend`); the turned
probes are refined at the match's resolution too (:func:`sfop.settle.judge_probes`),
and the :class:`sfop.ranking.Ranking` of those refined there decides and says its
doubts (:func:`search`).
"""

import dataclasses
import logging

from .init import point_map
from .ranking import Confidence, Merged, Ranking, SameMap, Stopped
from .refine import Checkpoint
from .sampling import sample_area
from .score import descriptor_residual
from .settle import Resolution, hypothesis, judge_probes, orientation_operators, settle
from .starts import CONTEST_STARTS, MATCH_STARTS, Seen

log = logging.getLogger("sfop")


@dataclasses.dataclass
class Decision:
    """The contest's outcome: the hypotheses (refined at the match's resolution where the
    contest settled them), the index of the winner, the doubts (sentences, [] when none)
    and the :class:`sfop.ranking.Confidence` of the winner."""

    hypotheses: list
    chosen: int
    unsure: list
    confidence: Confidence


def contest(sa, sb, init, run, generators=CONTEST_STARTS):
    """Refine the starts of ``generators`` (:mod:`sfop.starts`) at the contest's
    resolution, each generator asked once the starts of those before it are refined;
    return the hypotheses.

    A map that sends a part of a to the wrong place tears it from its neighbours (more
    Dirichlet energy), and one that folds a onto part of b leaves the rest of b
    uncovered: the :class:`sfop.ranking.Ranking` picks among them. The best-scored
    candidate (a start ``scored``) stays only when its map is near-isometric
    (``settings.scored_dirichlet``).

    On the contest's samples of a coarse-to-fine run, each start runs the schedule's
    first stage first; one whose map is then the same as an earlier hypothesis's
    (:func:`same_map_test`) stops there and is recorded in ``run.merged``: the contest
    would refine one map twice. The turned probe stops there too when it moves the
    descriptors far more than the best map (:class:`sfop.ranking.Stopped`, in
    ``run.stopped``): it could not end a doubt.
    """
    Qa, Qb = orientation_operators(sa, sb, init)
    seen = Seen(sa, sb, init, run)
    hypotheses = seen.hypotheses
    same_map = same_map_test(sa, sb, run)
    on = run.pairs_at(Resolution.CONTEST)

    def compete(start):
        """Refine one start (from its functional map a -> b) into ``hypotheses``."""
        fields = start.fields
        with run.timings.stage("init"):
            p2p = point_map(start.C, sa, sb, on, run.nn_method)
        warm = None
        if same_map is not None:
            # the schedule's first stage, then on only for a map not yet in the contest
            warm = Checkpoint()
            run.anchored(fields.get("anchors")).refine(sa, sb, p2p, on, checkpoint=warm, stop_after=1)
            twin = next(
                (i for i, g in enumerate(hypotheses) if i != start.parent and same_map(g.warm.cur, warm.cur)),
                None,
            )
            if twin is None and fields.get("turned") and turned_stops(warm.cur, fields):
                return
            if twin is not None:
                run.merged.append(Merged.of(fields, twin))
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
            p2p,
            run,
            Resolution.CONTEST,
            Qa,
            Qb,
            resume=warm,
            warm=warm,
            C0=start.C0,
            C_start=start.C,
            **fields,
        )
        seen.add(h, start)

    def turned_stops(cur, fields):
        """The turned probe's samples map ``cur`` after the first stage moves the
        descriptors ``turned_stop`` times as much as the winner's map (then recorded)."""
        res = descriptor_residual(sa, sb, cur, samples=on[0], area=same_map.area)
        ratio = res / max(seen.winner.descriptor, 1e-12)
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

    for generate in generators:
        for start in generate(seen):
            n = len(hypotheses)
            compete(start)
            if not (start.scored and len(hypotheses) > n):
                continue
            q = hypotheses[-1].quality
            if q.dirichlet > run.settings.scored_dirichlet:
                hypotheses.pop()
                seen.starts.pop()
                log.info(
                    "the best-scored candidate k0=%d orientation=%g leaves the contest: "
                    "Dirichlet ratio %.3f, above %.3f",
                    start.fields["k0"],
                    start.fields["orientation"],
                    q.dirichlet,
                    run.settings.scored_dirichlet,
                )
    return hypotheses


def extend(sa, sb, hypotheses, chosen, run, init, generators=MATCH_STARTS):
    """Ask each of ``generators`` (:mod:`sfop.starts`) in turn for its starts given the
    hypotheses so far and the winner ``hypotheses[chosen]``; refine each at the match's
    resolution (flips corrected) into a hypothesis that joins them, and the winner when
    it mends the winner's tears (:meth:`sfop.ranking.ContestSettings.mends`; a turned
    probe never does). Returns (hypotheses, chosen)."""
    seen = Seen(sa, sb, init, run, list(hypotheses), [None] * len(hypotheses), chosen)
    Qa, Qb = orientation_operators(sa, sb, init)
    for generate in generators:
        for start in generate(seen):
            winner = seen.winner
            h = hypothesis(sa, sb, start.p2p, run, Resolution.MATCH, Qa, Qb, C0=start.C0, **start.fields)
            wins = not h.turned and run.settings.mends(h, winner)
            log.info(
                "%s, refined %.3f, against the winner's %.3f%s",
                start.label,
                h.quality.value,
                winner.quality.value,
                "; it wins" if wins else "",
            )
            seen.add(h, start)
            if wins:
                seen.chosen = len(seen.hypotheses) - 1
    return seen.hypotheses, seen.chosen


def search(sa, sb, init, run):
    """The whole contest of a pair: :func:`contest`, settled at the match's resolution
    when it ran on its own samples (:func:`sfop.settle.settle`), :func:`extend`, the
    turned probes judged at the match's resolution; a :class:`Decision`."""
    hypotheses = contest(sa, sb, init, run)
    ranking = Ranking(hypotheses, sa.spectrum, sb.spectrum, run.settings)
    if run.level(Resolution.CONTEST) is Resolution.MATCH:
        hypotheses, chosen = extend(sa, sb, hypotheses, ranking.winner_index, run, init)
        ranking = Ranking(hypotheses, sa.spectrum, sb.spectrum, run.settings)
        winner = hypotheses[chosen]
        unsure = ranking.doubts(winner=winner)
        return Decision(
            hypotheses, chosen, unsure, Confidence.of(winner, ranking.gap(winner), run.settings, bool(unsure))
        )
    final, chosen = settle(sa, sb, hypotheses, run, init)
    # a start of MATCH_STARTS is refined at the match's resolution, like those refined again
    final, chosen = extend(sa, sb, final, chosen, run, init)
    if not final[chosen].turned:
        final = judge_probes(sa, sb, final, hypotheses, run, init)
    # each score compared at one resolution: the hypotheses refined again at the
    # match's with the winner's final scores, the others on the contest's samples
    n = len(hypotheses)
    again = [i for i, h in enumerate(final) if i >= n or h is not hypotheses[i]]
    dense = Ranking([final[i] for i in again], sa.spectrum, sb.spectrum, run.settings)
    unsure, gaps = dense.doubts(winner=final[chosen]), [dense.gap(final[chosen])]
    if chosen < n:  # a composite has no map on the contest's samples to compare there
        coarse = Ranking(
            [hypotheses[i] for i in range(n) if i == chosen or i not in again],
            sa.spectrum,
            sb.spectrum,
            run.settings,
        )
        unsure += coarse.doubts(winner=hypotheses[chosen], rivals_only=True)
        gaps.append(coarse.gap(hypotheses[chosen]))
    gaps = [g for g in gaps if g is not None]
    gap = min(gaps) if gaps else None
    return Decision(final, chosen, unsure, Confidence.of(final[chosen], gap, run.settings, bool(unsure)))


def same_map_test(sa, sb, run):
    """For a contest on its own samples, with a schedule whose first stage stays below
    its largest size (the part coarse to fine runs on those samples): a test of
    whether two maps of the contest's samples of a are the same map, apart
    (``settings.apart``) on at most ``settings.same_share`` of a's area (each sample
    standing for the area nearest to it, :class:`sfop.ranking.SameMap`); else None."""
    stages, k = run.schedule.stages, min(sa.spectrum.k, sb.spectrum.k)
    if run.coarse is None or len(stages) < 2:
        return None
    if max(min(sz, k) for sz in stages[0].sizes) >= min(run.schedule.k_max, k):
        return None
    return SameMap(sample_area(sa.spectrum, run.contest_pairs[0]), sb.spectrum.vertices, run.settings)
