"""Step 6: a collection of maps checks itself (``sfop batch --consistent``).

One pair's scores cannot tell a right map from a wrong one that is just as smooth
(a body turned front to back scores like the right map). A collection can: the
maps of a shape x to the other shapes, carried on through the maps between
those, must agree. When x's maps are all wrong the same way, they agree with each
other too (a wrong x composed with right maps elsewhere is wrong the same way), so
agreement alone does not say which is right; the collection's scores do, as
statistics over many maps.

:func:`check_collection`, over the maps of a collection (each given in one
direction; the other is read from it, :func:`sfop.pointmap.invert_map`):

1. per shape x, its maps out of x (inverses of the maps into x included) are grouped
   into clusters: two maps x -> y and x -> z are in one cluster when the map y -> z
   carries the first onto the second, on x's samples (apart, as the contest measures
   it, on at most :attr:`ConsistencySettings.share` of them);
2. a cluster of two maps or more is another way of seeing x (all of x's maps turned
   front to back agree with each other as the right ones do): it is right when its
   median score (:attr:`sfop.score.MapScore.value`) is below the largest cluster's by
   more than the contest's margin times ``sqrt(len(largest) / len(cluster))`` (a median
   of fewer maps spreads more) and below the limit below (the best such); else
   x's largest cluster is right, unless its maps' median score
   (:attr:`sfop.score.MapScore.value`) is above the collection's
   :attr:`ConsistencySettings.quantile` of the scores of the maps not touching x, plus
   the contest's margin; then the cluster with the lowest median score is right, if that
   median is below that limit; else (or when x's maps form one cluster above it) x is
   undecided: its maps are kept and reported;
3. every map in another cluster of x is a :class:`Suspect`; with ``rederive`` (``sfop
   batch --consistent``) it is re-derived through a shape w whose two maps (x's side
   and the other side) are both trusted, the best-scored such composition refined with
   the schedule (:func:`sfop.match` from ``p2p_init``), and replaced. Without (a plain
   ``sfop batch``) the suspects are only reported: they are the batch's doubts.

Everything is measured on samples (:attr:`ConsistencySettings.samples` per shape)
but the compositions and refinements of the maps replaced.
"""

import dataclasses
import logging

import numpy as np

from .constants import (
    CONSISTENCY_QUANTILE,
    CONSISTENCY_SAMPLES,
    CONSISTENCY_SHARE,
    UNSURE_APART,
    UNSURE_MARGIN,
)
from .pointmap import invert_map
from .ranking import apart_area
from .score import map_score

log = logging.getLogger("sfop")

MAX_ROUNDS = 4  # rounds of verdicts, each testing agreement without the last round's suspects


@dataclasses.dataclass(frozen=True)
class ConsistencySettings:
    """samples : per shape, where maps are compared. apart, share : two maps of x apart
    (on the target, sqrt-area units) on more than ``share`` of x's samples disagree.
    quantile, margin : a cluster whose median score is above this quantile of the
    collection's scores plus the margin looks wrong."""

    samples: int = CONSISTENCY_SAMPLES
    apart: float = UNSURE_APART
    share: float = CONSISTENCY_SHARE
    quantile: float = CONSISTENCY_QUANTILE
    margin: float = UNSURE_MARGIN


@dataclasses.dataclass(frozen=True)
class Suspect:
    """A given map outside the right cluster of one of its shapes. ``pair``: its key
    (source, target); ``shape``: the shape whose maps it disagreed with; ``reason``: why;
    ``score``: its :attr:`sfop.score.MapScore.value`."""

    pair: tuple
    shape: str
    reason: str
    score: float


@dataclasses.dataclass
class Replacement:
    """A map the collection replaced. ``pair``: its key (source, target); ``shape``: the
    shape whose maps it disagreed with; ``through``: the shape w of the composition;
    ``before``, ``after``: score values (:attr:`sfop.score.MapScore.value`) of the
    old and the new map; ``p2p``: the new map (input vertices of the source)."""

    pair: tuple
    shape: str
    through: str
    before: float
    after: float
    p2p: np.ndarray
    reason: str


@dataclasses.dataclass
class ShapeVerdict:
    """What the collection found for one shape: its clusters (lists of the other
    shapes, largest first), the median score of each, and the right one's index
    (None: undecided)."""

    shape: str
    clusters: list
    medians: list
    right: int = None


@dataclasses.dataclass
class Consistency:
    """The result of :func:`check_collection`: a :class:`ShapeVerdict` per shape checked,
    the :class:`Replacement` maps, the shapes left undecided, the re-derived maps not
    taken (they scored worse than the old map and than the collection's maps), and every
    :class:`Suspect` (replaced, kept or neither: ``doubted`` are those neither replaced
    nor kept, not re-derived or with no trusted path to re-derive them)."""

    verdicts: dict
    replaced: list
    undecided: list
    kept: list = dataclasses.field(default_factory=list)
    suspects: list = dataclasses.field(default_factory=list)

    @property
    def doubted(self):
        done = {r.pair for r in self.replaced} | {r.pair for r in self.kept}
        return [s for s in self.suspects if s.pair not in done]


class _Maps:
    """The collection's maps on working meshes, both directions (the missing one
    inverted on demand), and their scores."""

    def __init__(self, shapes, maps, settings):
        self.shapes, self.settings = shapes, settings
        self.work = {key: self.working(key, p2p) for key, p2p in maps.items()}
        self.given = set(self.work)
        self.score = {
            k: map_score(shapes[k[0]].spectrum, shapes[k[1]].spectrum, m).value for k, m in self.work.items()
        }
        self._inv = {}
        self.agree = {}  # shape -> its maps' agreements (_agreements)

    def working(self, key, p2p):
        """The map ``key`` (source, target) given on input vertices, on the working meshes."""
        sa, sb = self.shapes[key[0]], self.shapes[key[1]]
        return sb.repair.nearest[np.asarray(p2p)[sa.repair.original]]

    def replace(self, key, p2p, score):
        """The map ``key`` (source, target) replaced by ``p2p`` (input vertices) scoring ``score``."""
        self.work[key] = self.working(key, p2p)
        self.score[key] = score
        self._inv.pop(key[::-1], None)

    def samples(self, x):
        return self.shapes[x].fps(self.settings.samples)

    def has(self, a, b):
        return (a, b) in self.work or (b, a) in self.work

    def value(self, a, b):
        """The score of the map between a and b (whichever direction was given)."""
        return self.score[(a, b)] if (a, b) in self.score else self.score[(b, a)]

    def on(self, a, b, idx=None):
        """The map a -> b at working vertices ``idx`` of a (None: every vertex)."""
        if (a, b) in self.work:
            m = self.work[(a, b)]
            return m if idx is None else m[idx]
        if (a, b) not in self._inv:
            sa, sb = self.shapes[a].spectrum, self.shapes[b].spectrum
            self._inv[(a, b)] = invert_map(self.work[(b, a)], sa, sb)
        m = self._inv[(a, b)]
        return m if idx is None else m[idx]

    def neighbours(self, x):
        return sorted({b for a, b in self.work if a == x} | {a for a, b in self.work if b == x})


def _agreements(x, maps):
    """(y, z) -> whether x's maps to y and z agree through the map between y and z (both
    orders of every pair of x's neighbours that such a map joins), memoised on ``maps``:
    they do not change from one round to the next, only which of them are used."""
    if x in maps.agree:
        return maps.agree[x]
    s = maps.settings
    nb = maps.neighbours(x)
    idx = maps.samples(x)
    on = {y: maps.on(x, y, idx) for y in nb}
    ones = np.ones(len(idx))
    agree = {}
    for i, y in enumerate(nb):
        for z in nb[i + 1 :]:
            if maps.has(y, z):
                Vz = maps.shapes[z].spectrum.vertices
                apart = apart_area(maps.on(y, z, on[y]), on[z], ones, Vz, s.apart)  # samples apart
                agree[(y, z)] = agree[(z, y)] = apart <= s.share * len(idx)
    maps.agree[x] = agree
    return agree


def _clusters(x, maps, distrust):
    """x's neighbours grouped by agreement, largest first, through the maps between them
    not in ``distrust``; the neighbours that no such map could test are left out.

    One agreement is weak evidence (two maps wrong the same way carry a wrong map onto a
    right one), so a cluster is grown by majority: from the neighbour with the most
    agreements, a neighbour joins when it agrees with more than half of the members it
    was tested against, and leaves when it no longer does; then the next cluster from
    the rest.
    """
    agree = {k: ok for k, ok in _agreements(x, maps).items() if frozenset(k) not in distrust}

    def votes(y, members):
        return [agree[(y, z)] for z in members if z != y and (y, z) in agree]

    def joins(y, members):
        v = votes(y, members)
        return bool(v) and 2 * sum(v) > len(v)

    clusters, rest = [], sorted({y for y, _ in agree})
    while rest:
        seed = max(rest, key=lambda y: (sum(votes(y, rest)), -rest.index(y)))
        members = {seed}
        for _ in range(len(rest)):
            grown = {seed} | {y for y in rest if y != seed and joins(y, members)}
            if grown == members:
                break
            members = grown
        clusters.append(sorted(members))
        rest = [y for y in rest if y not in members]
    return sorted(clusters, key=lambda g: (-len(g), g))


def _verdict(x, maps, distrust):
    clusters = _clusters(x, maps, distrust)
    medians = [float(np.median([maps.value(x, y) for y in g])) for g in clusters]
    v = ShapeVerdict(shape=x, clusters=clusters, medians=medians)
    others = [val for (a, b), val in maps.score.items() if x not in (a, b)]
    if not clusters or not others:
        return v  # nothing tested, or nothing to compare with: undecided
    # scores within the contest's margin of each other cannot be told apart
    limit = float(np.quantile(others, maps.settings.quantile)) + maps.settings.margin
    # another way of seeing x (all of x's maps turned front to back agree with each other
    # as the right ones do): a cluster of two maps or more whose median score is below the
    # largest's by more than the margin, times sqrt(len(largest) / len(cluster)) (a median
    # of fewer maps spreads more), wins
    s, big = maps.settings, len(clusters[0])
    views = [
        i
        for i, g in enumerate(clusters[1:], 1)
        if len(g) >= 2 and medians[i] < medians[0] - s.margin * np.sqrt(big / len(g)) and medians[i] <= limit
    ]
    if views:
        v.right = min(views, key=lambda i: medians[i])
        return v
    if medians[0] <= limit:
        v.right = 0
        return v
    if len(clusters) == 1:
        return v  # all of x's maps agree and all score worse than the others: undecided
    best = int(np.argmin(medians))
    if medians[best] <= limit:
        v.right = best
    return v


def _suspects(verdicts):
    """pair (frozenset) -> (the shape at which it fell outside the right cluster, why)."""
    out = {}
    for x, v in verdicts.items():
        if v.right is None:
            continue
        for i, g in enumerate(v.clusters):
            if i == v.right:
                continue
            if v.right == 0:
                why = f"it disagrees with most maps of {x}"
            else:
                why = (
                    f"at {x} it agrees with {len(g) - 1} other map(s), but their median score "
                    f"{v.medians[i]:.3f} is worse than the collection's and than the "
                    f"{len(v.clusters[v.right])} map(s) it disagrees with ({v.medians[v.right]:.3f})"
                )
            for y in g:
                out.setdefault(frozenset((x, y)), (x, why))
    return out


def checkable(pairs):
    """Whether a collection with maps between ``pairs`` ((source, target) keys) can check
    anything: some shape has at least three neighbours, two of them joined by a map
    (a template's maps alone cannot: its scans have one neighbour each)."""
    nb = {}
    for a, b in pairs:
        nb.setdefault(a, set()).add(b)
        nb.setdefault(b, set()).add(a)
    return any(len(nb[x]) >= 3 for a, b in pairs if a != b for x in nb[a] & nb[b] if x not in (a, b))


def check_collection(shapes, maps, refine=None, settings=None, rederive=True):
    """Check a collection's maps against each other; re-derive the ones that disagree.

    shapes : name -> :class:`sfop.Shape` (prepared). maps : (source, target) ->
        (n_source,) point map on input vertices; a pair in one direction only.
    refine : ``refine(source, target, p2p_init) -> p2p`` (input vertices), e.g. a
        :func:`sfop.match` from ``p2p_init`` with the batch's options; None: the
        compositions are taken as they are.
    rederive : False: the suspects are found (``suspects``) but none is re-derived.

    A map that a shape's verdict puts outside its right cluster is not used to test
    the others' agreement in the next round (a wrong shape's maps would make the
    right maps into it look wrong); the rounds stop when the suspects stay the same.
    Returns a :class:`Consistency` (shapes with at least three neighbours are checked).
    """
    settings = settings or ConsistencySettings()
    m = _Maps(shapes, maps, settings)
    checked = [x for x in shapes if len(m.neighbours(x)) >= 3]
    suspect, verdicts = {}, {}
    for _ in range(MAX_ROUNDS):
        verdicts = {x: _verdict(x, m, suspect) for x in checked}
        found = _suspects(verdicts)
        if found == suspect:
            break
        suspect = found
    undecided = [x for x, v in verdicts.items() if v.right is None and v.clusters]
    suspects = [
        Suspect(key, *suspect[frozenset(key)], score=m.score[key])
        for key in sorted(m.given)
        if frozenset(key) in suspect
    ]
    replaced, kept = [], []
    # a re-derived map must score as well as the old one or as the collection's maps do
    limit = float(np.quantile(list(m.score.values()), settings.quantile)) + settings.margin
    untrusted = dict(suspect)
    for sus in suspects if rederive else []:
        key = sus.pair
        r = _rederive(*key, sus.shape, sus.reason, m, untrusted, refine)
        if r is None:
            continue
        if r.after <= max(r.before + settings.margin, limit):
            replaced.append(r)
            # re-derived through trusted maps and taken: a trusted leg for the suspects after it
            # (FAUST_a 092 -> 098: its paths ran through 092 -> 094, replaced before it)
            m.replace(key, r.p2p, r.after)
            untrusted.pop(frozenset(key))
        else:
            r.reason += f", but scores {r.after:.3f} against the old map's {r.before:.3f}: old map kept"
            log.warning("%s -> %s: %s", *key, r.reason)
            kept.append(r)
    return Consistency(
        verdicts=verdicts, replaced=replaced, undecided=undecided, kept=kept, suspects=suspects
    )


def _rederive(a, b, x, why, m, suspect, refine):
    """The best-scored composition a -> w -> b over trusted legs, refined; None: none."""
    sa, sb = m.shapes[a], m.shapes[b]
    best = None
    for w in m.shapes:
        if w in (a, b) or not (m.has(a, w) and m.has(w, b)):
            continue
        if frozenset((a, w)) in suspect or frozenset((w, b)) in suspect:
            continue
        p = m.on(w, b, m.on(a, w))
        val = map_score(sa.spectrum, sb.spectrum, p).value
        if best is None or val < best[0]:
            best = (val, w, p)
    if best is None:
        log.warning("%s -> %s: %s; no trusted path to re-derive it", a, b, why)
        return None
    _, w, p = best
    p2p = sa.repair.pull_map(p, sb.repair)
    if refine is not None:
        p2p = np.asarray(refine(a, b, p2p))
    after = map_score(sa.spectrum, sb.spectrum, m.working((a, b), p2p)).value
    reason = f"{why}; re-derived through {w}"
    return Replacement(
        pair=(a, b), shape=x, through=w, before=m.score[(a, b)], after=after, p2p=p2p, reason=reason
    )
