"""Part recombination: a map right but on a part, and another map right on that part.

The contest's maps can each be wrong on a different part of a body: the winner
matches the arms and sends each leg to the other one's place, orientation kept
(no flip to undo, :mod:`sfop.symmetry`), while a candidate of the other direction
has the legs right and an arm wrong (TOSCA_r david13 -> david6: 29.8 and 7.0;
docs/method.md). Where the winner and another map (a contest hypothesis, or a
candidate initial map of either direction) send a connected part of a far apart
(more than the contest's ``apart``), the winner with the other map on some of
those parts is a *composite*. The best-scored composite of all the other maps,
refined with the schedule (:func:`sfop.contest.hypothesis`), competes with the
winner: a map right everywhere tears nowhere, so the Dirichlet ratio
(:mod:`sfop.score`) prefers it.

Where no map has the part right (both arms swapped, orientation kept, in every
hypothesis: FAUST_remeshed mc 092 -> dense 089, 22.0), the winner's own tears say
where it is wrong: cut a's edges whose images are apart, and the parts cut off from
the largest piece (:func:`torn_parts`) are placed again from their distances along
the surface to that piece's points (:func:`replaced`), whose images the winner has
right; refined, that map competes in the same way.
"""

import dataclasses
import itertools
import logging

import numpy as np

from .constants import RECOMBINE_CUTS, RECOMBINE_PARTS, RECOMBINE_SHARE, REPLACE_LANDMARKS
from .contest import Resolution, apart_mask, hypothesis, orientation_operators, ranked_candidates
from .geometry import edge_table, pair_components
from .init import point_map
from .landmarks import landmark_distances
from .pointmap import nearest_neighbors
from .sampling import farthest_point_sampling
from .score import MapScore, map_score
from .symmetry import long_axis, shape_turn

log = logging.getLogger("sfop")


@dataclasses.dataclass(frozen=True)
class Part:
    """A connected part of a (``mask``: (n_a,) bool) and its share of a's area."""

    share: float
    mask: np.ndarray


@dataclasses.dataclass(frozen=True)
class Composite:
    """The winner's map with another map's on ``parts`` of a (``share`` of its area):
    ``p2p`` (n_a,) and its :class:`sfop.score.MapScore`; ``donor`` names the other map."""

    p2p: np.ndarray
    score: MapScore
    parts: int
    share: float
    donor: str


def apart_parts(spec_a, spec_b, p, q, apart, least=RECOMBINE_SHARE, most=RECOMBINE_PARTS):
    """The connected parts of a (through its mesh edges) where the maps ``p`` and ``q``
    (n_a,) send each vertex more than ``apart`` apart on b, largest first: those of at
    least ``least`` of a's area, ``most`` of them at most. A list of :class:`Part`."""
    far = apart_mask(p, q, spec_b.vertices, apart)
    F = spec_a.faces
    e = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    n = len(far)
    label = np.where(far, pair_components(n, e[far[e[:, 0]] & far[e[:, 1]]]), -1)
    share = np.bincount(label[far], weights=spec_a.mass[far], minlength=n) / spec_a.mass.sum()
    parts = [Part(float(share[i]), label == i) for i in np.unique(label[far]) if share[i] >= least]
    parts.sort(key=lambda x: -x.share)
    return parts[:most]


def cut_parts(spec_a, spec_b, p, q, apart, cuts=RECOMBINE_CUTS, least=RECOMBINE_SHARE):
    """The parts of a where ``p`` and ``q`` are more than ``apart`` apart on b, on one
    side of a plane across a's longest principal axis (:func:`sfop.symmetry.long_axis`),
    one plane at each area quantile of ``cuts``, each side: where a map and its half
    turn are apart nearly everywhere, these are the halves of a body that one of them
    may have right (legs turned, upper body right). A list of :class:`Part`, those of
    at least ``least`` of a's area."""
    c, axis = long_axis(spec_a)
    z = (spec_a.vertices - c) @ axis
    far = apart_mask(p, q, spec_b.vertices, apart)
    order = np.argsort(z)
    at = np.searchsorted(np.cumsum(spec_a.mass[order]), np.asarray(cuts) * spec_a.mass.sum())
    out = []
    for t in z[order[np.minimum(at, len(z) - 1)]]:
        for side in (z < t, z >= t):
            mask = side & far
            share = float(spec_a.mass[mask].sum() / spec_a.mass.sum())
            if share >= least:
                out.append(Part(share, mask))
    return out


def best_composite(spec_a, spec_b, p, q, apart, donor="", cut=False):
    """The best-scored (lowest :attr:`sfop.score.MapScore.value`) of the maps ``p`` with
    ``q`` on some of their :func:`apart_parts` (every non-empty subset), or with
    ``cut``, on one of their :func:`cut_parts`: a :class:`Composite`, or None where
    they differ on no such part."""
    parts = cut_parts(spec_a, spec_b, p, q, apart) if cut else apart_parts(spec_a, spec_b, p, q, apart)
    best = None
    for r in range(1, 2 if cut else len(parts) + 1):
        for chosen in itertools.combinations(parts, r):
            mask = np.logical_or.reduce([x.mask for x in chosen])
            c = np.where(mask, q, p)
            score = map_score(spec_a, spec_b, c)
            if best is None or score.value < best.score.value:
                share = sum(x.share for x in chosen)
                best = Composite(c, score, len(chosen), share, donor)
    return best


def torn_parts(spec_a, spec_b, p2p, apart, least=RECOMBINE_SHARE):
    """Where the map ``p2p`` (n_a,) tears: the largest piece of a left when every edge
    whose two ends it sends more than ``apart`` (sqrt-area units) apart on b is cut,
    as an (n_a,) bool mask, and the pieces of at least ``least`` of a's area cut off
    from it, in the same connected component of a's mesh (a list of :class:`Part`,
    largest first). A right map cuts nothing off: its images of an edge's two ends
    are an edge or two apart, a hundredth of ``apart``."""
    edges = edge_table(spec_a.faces)[0]
    p2p = np.asarray(p2p, dtype=np.int64)
    far = apart_mask(p2p[edges[:, 0]], p2p[edges[:, 1]], spec_b.vertices, apart)
    n = spec_a.n_vertices
    whole, piece = pair_components(n, edges), pair_components(n, edges[~far])
    share = np.bincount(piece, weights=spec_a.mass, minlength=n) / spec_a.mass.sum()
    main = int(np.argmax(share))
    body = whole[piece == main][0]
    cut = np.unique(piece[(whole == body) & (piece != main)])
    parts = [Part(float(share[i]), piece == i) for i in cut if share[i] >= least]
    parts.sort(key=lambda x: -x.share)
    return piece == main, parts


def replaced(spec_a, spec_b, p2p, main, mask, landmarks=REPLACE_LANDMARKS):
    """``p2p`` (n_a,) with the vertices of ``mask`` sent again, each to the vertex of b
    whose distances along the surface to the images of ``landmarks`` farthest-point
    samples of ``main`` (bool masks of a) are nearest to its own distances to those
    samples (:func:`sfop.landmarks.landmark_distances`): where ``p2p`` is right on
    ``main``, a part that is torn off and sent to the wrong limb comes back to its own
    side, which distances from the rest of the body tell apart as no intrinsic
    descriptor does. A copy."""
    on = np.flatnonzero(main)
    s = on[farthest_point_sampling(spec_a.vertices[on], min(int(landmarks), len(on)))]
    da, db = landmark_distances(spec_a, s), landmark_distances(spec_b, p2p[s])
    out = np.array(p2p, dtype=np.int64)
    out[mask] = nearest_neighbors(da[mask], db)
    return out


def donors(sa, sb, hypotheses, chosen, run, init):
    """The other maps a winner's parts may come from, as (label, fields, dense p2p,
    turned): the contest's other hypotheses, then the winner turned half a turn about
    a's longest axis (:func:`sfop.symmetry.turn_map`), then the candidates of both
    directions, b -> a not with ``init.directions`` "forward"
    (:func:`sfop.contest.ranked_candidates`, each direction ranked once; a b -> a
    candidate read a -> b from its transposed functional map). ``turned``: a turned
    map, apart from the winner nearly everywhere, whose parts are :func:`cut_parts`."""
    out = []
    for i, h in enumerate(hypotheses):
        if i != chosen:
            fields = dict(direction=h.direction, k0=h.k0, orientation=h.orientation)
            out.append((f"hypothesis {i}" + (" (turned)" if h.turned else ""), fields, h.p2p, h.turned))
    w = hypotheses[chosen]
    if not w.turned:
        fields = dict(direction=w.direction, k0=w.k0, orientation=w.orientation)
        out.append(("the winner turned", fields, w.p2p[shape_turn(sa)], True))
    for reverse, direction in enumerate(("a->b", "b->a")):
        if reverse and init.directions == "forward":
            break
        ranked = ranked_candidates(sa, sb, init, run, reverse)
        for c in ranked:
            with run.timings.stage("init"):
                p2p = point_map(c.C.T if reverse else c.C, sa, sb, None, run.nn_method)
            fields = dict(direction=direction, k0=c.k0, orientation=c.orientation)
            out.append((f"candidate {direction} k0={c.k0} orientation={c.orientation:g}", fields, p2p, False))
    return out


def recombine(sa, sb, hypotheses, chosen, run, init):
    """Where the winner ``hypotheses[chosen]`` looks torn (Dirichlet ratio above
    ``run.settings.recombine_dirichlet``), its best-scored :func:`best_composite` with
    any of :func:`donors`, when that scores better than the winner by more than the
    contest's margin, is refined at the match's resolution (flips corrected) and
    joins the hypotheses; it wins when it still scores better by more than the margin,
    misses no more landmarks, keeps its orientation and no longer looks torn
    (:meth:`sfop.contest.ContestSettings.suspect`). A winning composite that took a
    part from a turned donor is followed by its own turned probe, refined at the
    match's resolution, as the contest's is (its doubt). Where the winner then still
    looks torn and :func:`torn_parts` cuts parts off it, the winner with those parts
    :func:`replaced` competes in the same way. Returns (hypotheses, chosen)."""
    if not init.recombine:
        return hypotheses, chosen
    hypotheses, chosen = _composite(sa, sb, hypotheses, chosen, run, init)
    return replace_torn(sa, sb, hypotheses, chosen, run, init)


def _wins(h, winner, s):
    # it must mend the tear: a map that still looks torn is another wrong map
    # (FAUST_remeshed qes 099 -> FAUST_r 094: arms swapped, 14.98; composite 16.68 at 1.201)
    return (
        (h.misses, h.flipped) <= (winner.misses, winner.flipped)
        and h.quality.value < winner.quality.value - s.margin
        and not s.suspect(h)
    )


def replace_torn(sa, sb, hypotheses, chosen, run, init):
    """Where the winner ``hypotheses[chosen]`` looks torn (Dirichlet ratio above
    ``run.settings.recombine_dirichlet``) and :func:`torn_parts` cuts parts off its map,
    the winner with those parts :func:`replaced`, refined at the match's resolution,
    joins the hypotheses, and wins as a composite does (:func:`recombine`). Returns
    (hypotheses, chosen)."""
    winner, s = hypotheses[chosen], run.settings
    if winner.quality.dirichlet <= s.recombine_dirichlet:
        return hypotheses, chosen
    main, parts = torn_parts(sa.spectrum, sb.spectrum, winner.p2p, s.apart)
    if not parts:
        log.info("torn parts: none cut off the winner's map")
        return hypotheses, chosen
    mask = np.logical_or.reduce([x.mask for x in parts])
    share = sum(x.share for x in parts)
    start = replaced(sa.spectrum, sb.spectrum, winner.p2p, main, mask)
    Qa, Qb = orientation_operators(sa, sb, init)
    fields = dict(direction=winner.direction, k0=winner.k0, orientation=winner.orientation)
    h = hypothesis(sa, sb, start, run, Resolution.MATCH, Qa, Qb, C0=winner.C0, parts=share, **fields)
    wins = _wins(h, winner, s)
    log.info(
        "torn parts: the winner with %d part(s), %.0f%% of the source's area, placed again from "
        "the rest: refined %.3f, against the winner's %.3f%s",
        len(parts),
        100 * share,
        h.quality.value,
        winner.quality.value,
        "; it wins" if wins else "",
    )
    return [*hypotheses, h], len(hypotheses) if wins else chosen


def _composite(sa, sb, hypotheses, chosen, run, init):
    winner, s = hypotheses[chosen], run.settings
    if winner.quality.dirichlet <= s.recombine_dirichlet:
        return hypotheses, chosen
    Qa, Qb = orientation_operators(sa, sb, init)
    best, best_fields, best_turned = None, None, False
    for label, fields, p2p, turned in donors(sa, sb, hypotheses, chosen, run, init):
        c = best_composite(sa.spectrum, sb.spectrum, winner.p2p, p2p, s.apart, label, cut=turned)
        if c is not None and (best is None or c.score.value < best.score.value):
            best, best_fields, best_turned = c, fields, turned
    if best is None or best.score.value >= winner.quality.value - s.margin:
        log.info("part recombination: no composite beats the winner's %.3f", winner.quality.value)
        return hypotheses, chosen
    h = hypothesis(
        sa, sb, best.p2p, run, Resolution.MATCH, Qa, Qb, C0=winner.C0, parts=best.share, **best_fields
    )
    wins = _wins(h, winner, s)
    log.info(
        "part recombination: the winner with %s on %d part(s), %.0f%% of the source's area: "
        "%.3f, refined %.3f, against the winner's %.3f%s",
        best.donor,
        best.parts,
        100 * best.share,
        best.score.value,
        h.quality.value,
        winner.quality.value,
        "; it wins" if wins else "",
    )
    hypotheses = [*hypotheses, h]
    if not wins:
        return hypotheses, chosen
    if best_turned:
        # a part taken from a turned map: the composite's own turned probe, refined at
        # the match's resolution, is its doubt (a shape the half turn maps onto itself)
        probe = hypothesis(
            sa,
            sb,
            h.p2p[shape_turn(sa)],
            run,
            Resolution.MATCH,
            Qa,
            Qb,
            C0=winner.C0,
            turned=True,
            **best_fields,
        )
        return [*hypotheses, probe], len(hypotheses) - 1
    return hypotheses, len(hypotheses) - 1
