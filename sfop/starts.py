"""Step 4b: the starts of the hypothesis space, one small generator per kind.

A start is a map for the settle loop (:mod:`sfop.settle`) to refine into a
:class:`sfop.ranking.Hypothesis`: a descriptor candidate's functional map, a map
composed with a self-map of the source (its half turn), or a composite of maps on
parts. The contest (:mod:`sfop.contest`) asks every generator of a phase in turn for
its starts, given what it has seen so far (:class:`Seen`), and refines them before it
asks the next. The generators, registered here and nowhere else:

- ``CONTEST_STARTS``, refined on the contest's samples first (coarse to fine):
  :func:`descriptor` (the a -> b candidates), :func:`reverse` (the b -> a ones, when
  a -> b's best looks torn), :func:`sparse` (consistent sets of the shapes' tips
  through the landmark path, when the best descriptor start looks torn: the second,
  independent source), :func:`reanchored` (each such map again, keeping spread points
  of its own), :func:`turned` (the best so far turned front to back: the
  probe a doubt needs).
- ``MATCH_STARTS``, refined at the match's resolution once the contest is settled:
  :func:`composite` (the winner with other maps on its torn parts),
  :func:`composite_turned` (such a composite's own turned probe), :func:`torn` (the
  winner's torn parts placed again from the rest).
"""

import dataclasses
import logging

import numpy as np

from .constants import REANCHOR_POINTS
from .init import initial_fmap, point_map, rank_initial_maps, to_refine
from .landmarks import Landmarks, landmark_distances
from .pointmap import fmap_from_pointmap
from .ranking import Ranking
from .recombine import best_composite, replaced, torn_parts
from .sparse import consistent_sets, extremities
from .symmetry import shape_turn

log = logging.getLogger("sfop")


@dataclasses.dataclass
class Start:
    """One start. fields : the :class:`sfop.ranking.Hypothesis` fields it sets
    (direction, k0, orientation; turned, parts). C0 : the initial functional map behind
    it. C : a contest start's functional map a -> b (the point map is read from it on
    the contest's samples); p2p : a match start's point map (n_a,) of a's working mesh.
    scored : the best-scored candidate (:func:`sfop.init.to_refine`), which leaves the
    contest when its map is not near-isometric. parent : the index of the hypothesis
    it was made from to be refined again (:func:`reanchored`), never merged into it.
    donor_turned : a composite that took a
    part from a turned map. label : what the log says of it."""

    fields: dict
    C0: np.ndarray = None
    C: np.ndarray = None
    p2p: np.ndarray = None
    scored: bool = False
    donor_turned: bool = False
    label: str = ""
    parent: int = None


@dataclasses.dataclass
class Seen:
    """What the generators see: the pair, the match's :class:`sfop.init.InitSettings`
    and :class:`sfop.settle.Run`, the hypotheses so far with the :class:`Start` of each
    (None for one the contest made before this phase) and, once the contest is
    settled, the index of the winner (``chosen``)."""

    sa: object
    sb: object
    init: object
    run: object
    hypotheses: list = dataclasses.field(default_factory=list)
    starts: list = dataclasses.field(default_factory=list)
    chosen: int = None

    @property
    def winner(self):
        """The settled winner, or the best of the hypotheses so far by the one ranking."""
        if self.chosen is not None:
            return self.hypotheses[self.chosen]
        return Ranking(self.hypotheses, self.sa.spectrum, self.sb.spectrum, self.run.settings).winner

    def add(self, h, start):
        self.hypotheses.append(h)
        self.starts.append(start)


def origin(h, **more):
    """The fields of a start made from ``h`` (its direction, k0, orientation and
    source) and ``more``."""
    return dict(direction=h.direction, k0=h.k0, orientation=h.orientation, source=h.source, **more)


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


def descriptor(seen, reverse=False):
    """The ``init.refined`` best-ranked candidates of a -> b and, with ``init.scored``,
    the best-scored (:func:`sfop.init.to_refine`); with ``reverse``, those of b -> a, each
    started a -> b from its transposed functional map (for a near-isometry, the inverse
    map's), the best-scored not among them."""
    init, run = seen.init, seen.run
    ranked = ranked_candidates(seen.sa, seen.sb, init, run, reverse)
    picks = to_refine(ranked, init.refined, init.scored and not reverse, run.settings.margin)
    return [
        Start(
            dict(direction="b->a" if reverse else "a->b", k0=r.k0, orientation=r.orientation),
            C0=r.C0.T if reverse else r.C0,
            C=r.C.T if reverse else r.C,
            scored=i >= init.refined,
        )
        for i, r in enumerate(picks)
    ]


def reverse(seen):
    """The b -> a candidates (:func:`descriptor`): always with ``init.directions`` "both",
    never with "forward", with "auto" only when the best map so far is suspect
    (:meth:`sfop.ranking.ContestSettings.suspect`): FAUST_r 082, 085 -> 094 were the
    body turned front to back a -> b (Dirichlet ratios 1.02-1.03, errors 55)."""
    d, s = seen.init.directions, seen.run.settings
    if d == "forward" or (d == "auto" and not s.suspect(seen.winner)):
        return []
    return descriptor(seen, reverse=True)


def sparse(seen):
    """With ``init.sparse`` and no landmarks given, where the best map so far is torn
    everywhere (Dirichlet ratio above ``settings.sparse_dirichlet``; a map torn
    at a limb is left to the starts made from a torn winner, and a tie between maps that
    look right is a symmetry the tips share): one start
    per consistent set of the shapes' tips (:func:`sfop.sparse.consistent_sets`), the
    initial functional map of size ``init.k`` with the distances to the set's tips
    joined to the descriptors, refined keeping the set as landmarks are kept (the
    landmark path: ``anchors``). Symmetric sets (a body's left and
    right swapped) are separate starts; the ranking decides. None for shapes without
    tips. TOSCA_r gorilla -> man: every descriptor start lands on a torn map."""
    init, run = seen.init, seen.run
    if not init.sparse or run.landmarks is not None or not seen.hypotheses:
        return []
    if seen.winner.quality.dirichlet <= run.settings.sparse_dirichlet:  # torn at a limb at most: mended
        return []
    spec_a, spec_b = seen.sa.spectrum, seen.sb.spectrum
    with run.timings.stage("init"):
        sets = consistent_sets(extremities(spec_a), extremities(spec_b))
        out = []
        for i, found in enumerate(sets):
            lm = found.landmarks
            lm = Landmarks(lm.a, lm.b, landmark_distances(spec_a, lm.a), landmark_distances(spec_b, lm.b))
            C0 = initial_fmap(
                seen.sa,
                seen.sb,
                k0=init.k,
                descriptor_step=init.descriptor_step,
                weights=init.weights,
                orientation=init.orientation,
                landmarks=lm,
            )
            fields = dict(
                direction="a->b", k0=C0.shape[0], orientation=init.orientation, source="sparse", anchors=lm
            )
            label = f"sparse set {i}: {len(found.landmarks)} tips, distortion {found.distortion:.3f}"
            out.append(Start(fields, C0=C0, C=C0, label=label))
    log.info("sparse starts: %d consistent set(s) of tips", len(out))
    return out


def reanchored(seen):
    """Each sparse hypothesis refined from its tips, again from its own map keeping
    ``REANCHOR_POINTS`` well-spread points of a (farthest-point samples) on their images:
    the tips of two bodies are not the same points (a gorilla's fist, a man's
    fingertips), and pinning them tears the map near them; spread points of a map already
    in the right basin do not. TOSCA_r nonIsometric, the four pairs whose tips' winner
    was the body turned front to back: re-anchored, the right map scores best on each."""
    sa, sb, run = seen.sa, seen.sb, seen.run
    out = []
    for i, (h, start) in enumerate(zip(seen.hypotheses, seen.starts, strict=True)):
        if h.source != "sparse" or h.turned or start is None or start.parent is not None:
            continue
        with run.timings.stage("init"):
            ia = sa.fps(REANCHOR_POINTS)
            ib = h.p2p[ia]
            if len(np.unique(ib)) < len(ib):  # two points onto one: not a set of landmarks
                continue
            lm = Landmarks(ia, ib, landmark_distances(sa.spectrum, ia), landmark_distances(sb.spectrum, ib))
            k0 = h.C_start.shape[0]
            C = fmap_from_pointmap(h.p2p, sa.spectrum.evecs, sa.spectrum.mass, sb.spectrum.evecs, k0, k0)
        label = f"hypothesis {i} re-anchored at {REANCHOR_POINTS} spread points"
        out.append(Start(origin(h, anchors=lm), C0=h.C0, C=C, label=label, parent=i))
    return out


def turned(seen):
    """With ``init.turned``, the best map so far composed with a's half turn about its
    longest axis (:func:`sfop.symmetry.turn_map`), read as a functional map of the
    best's start size: a probe. A body matched front to back scores like the right map,
    so the turned map wins only when two starts decide the tie
    (:meth:`sfop.ranking.Ranking.supported_turn`); when it scores as well and keeps the
    descriptors as well it is a doubt (:meth:`sfop.ranking.Ranking.contender`)."""
    if not (seen.init.turned and seen.hypotheses):
        return []
    sa, sb, run = seen.sa, seen.sb, seen.run
    best = seen.winner
    with run.timings.stage("init"):
        p2p = best.p2p[shape_turn(sa)]
        k0 = best.C_start.shape[0]
        C = fmap_from_pointmap(p2p, sa.spectrum.evecs, sa.spectrum.mass, sb.spectrum.evecs, k0, k0)
    fields = origin(best, turned=True)
    return [Start(fields, C0=best.C0, C=C)]


def donors(seen):
    """The other maps a winner's parts may come from, as (label, fields, dense p2p,
    turned): the other hypotheses, then the winner turned half a turn about a's
    longest axis (:func:`sfop.symmetry.turn_map`), then the candidates of both
    directions, b -> a not with ``init.directions`` "forward" (each direction ranked
    once; a b -> a candidate read a -> b from its transposed functional map).
    ``turned``: a turned map, apart from the winner nearly everywhere, whose parts are
    :func:`sfop.recombine.cut_parts`."""
    sa, sb, init, run = seen.sa, seen.sb, seen.init, seen.run
    out = []
    for i, h in enumerate(seen.hypotheses):
        if i != seen.chosen:
            out.append((f"hypothesis {i}" + (" (turned)" if h.turned else ""), origin(h), h.p2p, h.turned))
    w = seen.winner
    if not w.turned:
        out.append(("the winner turned", origin(w), w.p2p[shape_turn(sa)], True))
    for rev, direction in enumerate(("a->b", "b->a")):
        if rev and init.directions == "forward":
            break
        for c in ranked_candidates(sa, sb, init, run, rev):
            with run.timings.stage("init"):
                p2p = point_map(c.C.T if rev else c.C, sa, sb, None, run.nn_method)
            fields = dict(direction=direction, k0=c.k0, orientation=c.orientation)
            out.append((f"candidate {direction} k0={c.k0} orientation={c.orientation:g}", fields, p2p, False))
    return out


def _torn_winner(seen):
    """The winner, when part recombination is on and it looks torn (Dirichlet ratio above
    ``settings.recombine_dirichlet``); else None."""
    w = seen.winner
    if not seen.init.recombine or w.quality.dirichlet <= seen.run.settings.recombine_dirichlet:
        return None
    return w


def composite(seen):
    """Where the winner looks torn, its best-scored composite
    (:func:`sfop.recombine.best_composite`) with any of :func:`donors`, when that scores
    better than the winner by more than the contest's margin: a map right everywhere
    tears nowhere, so the Dirichlet ratio prefers it (TOSCA_r david13 -> david6)."""
    winner = _torn_winner(seen)
    if winner is None:
        return []
    s = seen.run.settings
    best, best_fields, best_turned = None, None, False
    for label, fields, p2p, is_turned in donors(seen):
        c = best_composite(seen.sa.spectrum, seen.sb.spectrum, winner.p2p, p2p, s.apart, label, cut=is_turned)
        if c is not None and (best is None or c.score.value < best.score.value):
            best, best_fields, best_turned = c, fields, is_turned
    if best is None or best.score.value >= winner.quality.value - s.margin:
        log.info("part recombination: no composite beats the winner's %.3f", winner.quality.value)
        return []
    label = (
        f"part recombination: the winner with {best.donor} on {best.parts} part(s), "
        f"{100 * best.share:.0f}% of the source's area: {best.score.value:.3f}"
    )
    fields = dict(best_fields, parts=best.share)
    return [Start(fields, C0=winner.C0, p2p=best.p2p, donor_turned=best_turned, label=label)]


def composite_turned(seen):
    """A winning composite that took a part from a turned donor: its own turned probe
    is its doubt (a shape the half turn maps onto itself)."""
    start = seen.starts[seen.chosen] if seen.chosen < len(seen.starts) else None
    if start is None or not start.donor_turned:
        return []
    w = seen.winner
    p2p = w.p2p[shape_turn(seen.sa)]
    return [Start(origin(w, turned=True), C0=start.C0, p2p=p2p, label="the composite turned")]


def torn(seen):
    """Where the winner looks torn and :func:`sfop.recombine.torn_parts` cuts parts off
    its map, the winner with those parts :func:`sfop.recombine.replaced` (FAUST_remeshed
    mc 092 -> dense 089: both arms swapped in every hypothesis, 22.0)."""
    winner = _torn_winner(seen)
    if winner is None:
        return []
    sa, sb = seen.sa, seen.sb
    main, parts = torn_parts(sa.spectrum, sb.spectrum, winner.p2p, seen.run.settings.apart)
    if not parts:
        log.info("torn parts: none cut off the winner's map")
        return []
    mask = np.logical_or.reduce([x.mask for x in parts])
    share = sum(x.share for x in parts)
    p2p = replaced(sa.spectrum, sb.spectrum, winner.p2p, main, mask)
    fields = origin(winner, parts=share)
    label = (
        f"torn parts: the winner with {len(parts)} part(s), {100 * share:.0f}% of the source's area, "
        "placed again from the rest"
    )
    return [Start(fields, C0=winner.C0, p2p=p2p, label=label)]


CONTEST_STARTS = (descriptor, reverse, sparse, reanchored, turned)
MATCH_STARTS = (composite, composite_turned, torn)
