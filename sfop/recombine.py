"""Part recombination: a map right but on a part, and another map right on that part.

The contest's maps can each be wrong on a different part of a body: the winner
matches the arms and sends each leg to the other one's place, orientation kept
(no flip to undo, :mod:`sfop.symmetry`), while a candidate of the other direction
has the legs right and an arm wrong (TOSCA_r david13 -> david6: 29.8 and 7.0;
docs/method.md). Where the winner and another map (a contest hypothesis, or a
candidate initial map of either direction) send a connected part of a far apart
(more than the contest's ``apart``), the winner with the other map on some of
those parts is a *composite*. The best-scored composite of all the other maps,
refined with the schedule, competes with the winner (:func:`sfop.starts.composite`):
a map right everywhere tears nowhere, so the Dirichlet ratio (:mod:`sfop.score`)
prefers it.

Where no map has the part right (both arms swapped, orientation kept, in every
hypothesis: FAUST_remeshed mc 092 -> dense 089, 22.0), the winner's own tears say
where it is wrong: cut a's edges whose images are apart, and the parts cut off from
the largest piece (:func:`torn_parts`) are placed again from their distances along
the surface to that piece's points (:func:`replaced`), whose images the winner has
right; refined, that map competes in the same way (:func:`sfop.starts.torn`). This
module holds the geometry of both; the starts are made in :mod:`sfop.starts`.
"""

import dataclasses
import itertools

import numpy as np

from .constants import RECOMBINE_CUTS, RECOMBINE_PARTS, RECOMBINE_SHARE, REPLACE_LANDMARKS
from .geometry import edge_table, pair_components
from .landmarks import landmark_distances
from .pointmap import nearest_neighbors
from .ranking import apart_mask
from .sampling import farthest_point_sampling
from .score import MapScore, map_score
from .symmetry import long_axis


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
