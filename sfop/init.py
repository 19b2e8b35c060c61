"""Step 3: the initial map. Candidate functional maps, briefly refined and ranked.

One descriptor-preserving functional map (:func:`initial_fmap`, the energy of
:mod:`sfop.fmap`) depends on its size k0 and on the weight of the orientation
term, and no single choice suits every pair. :func:`rank_initial_maps` solves
several candidates exactly, refines each briefly on farthest-point samples
(ZoomOut 20 -> 100, :data:`sfop.constants.PROBE_SCHEDULE`) and ranks them
without ground truth: orientation-preserving first, then the most isometric
(lowest :func:`orthogonality_defect`). :func:`to_refine` picks those the contest
refines: the best-ranked, and the best-scored by the contest's own score.

The settings of this step (the ``init`` block of a schedule) are an
:class:`InitSettings`.
"""

import dataclasses

import numpy as np

from .constants import DEFAULT_WEIGHTS, PROBE_SAMPLES, PROBE_SCHEDULE, SAMPLE_THRESHOLD, UNSURE_APART
from .errors import InputError
from .filters import DIRECTIONS, get_schedule, parse_init
from .fmap import (
    fmap_terms,
    multiplication_operators,
    nested_fmap_terms,
    orientation_operators,
    solve_fmap,
)
from .landmarks import landmark_misses, landmark_scale
from .parallel import share_small
from .pointmap import pointmap_from_fmap
from .refine import refine
from .sampling import sample_area
from .score import MapScore, map_score


@dataclasses.dataclass(frozen=True)
class CandidateSpec:
    """One candidate initial map: its size k0 and the orientation term's signed weight."""

    k: int
    orientation: float


@dataclasses.dataclass(frozen=True)
class InitSettings:
    """Settings of the initial map and of the hypothesis contest (a schedule's ``init``).

    k, orientation : size and orientation weight of the single initial map used
        when ``candidates`` is empty (no search).
    descriptor_step : every how many WKS descriptors enter the energy.
    weights : energy weights overriding :data:`sfop.constants.DEFAULT_WEIGHTS`.
    candidates : the candidate initial maps ranked by :func:`rank_initial_maps`.
    refined : how many of the best-ranked candidates are refined fully and compete.
    scored : the best-scored a -> b candidate competes too when it scores clearly
        better than them (:func:`to_refine`).
    directions : "auto" (also b -> a when a -> b looks torn or flipped), "both", "forward".
    turned : the contest's best map turned half a turn about a's longest axis is
        refined as a probe for a front/back confusion (:func:`sfop.symmetry.turn_map`):
        it is a doubt when it scores as well, and wins only when two starts decide
        that tie (:meth:`sfop.ranking.Ranking.supported_turn`).
    recombine : where the winner looks torn, it with another map on some parts of a
        competes too (:func:`sfop.starts.composite`, :func:`sfop.starts.torn`).
    sparse : where the best descriptor start is torn everywhere, consistent sets of the
        shapes' tips start maps too (:func:`sfop.starts.sparse`).
    """

    k: int = 30
    descriptor_step: int = 5
    orientation: float = 1.0
    weights: dict = dataclasses.field(default_factory=dict)
    directions: str = "auto"
    refined: int = 2
    scored: bool = True
    turned: bool = True
    recombine: bool = True
    sparse: bool = True
    candidates: tuple = tuple(CandidateSpec(k, o) for k in (20, 30, 40, 50) for o in (0.3, 3.0))

    @classmethod
    def from_blocks(cls, *blocks):
        """Defaults updated by each ``init`` block in turn (dicts in the schedule format).

        Each block is validated (``FilterBankError`` naming the key); a candidate
        without an orientation takes the settings' ``orientation``.
        """
        values = {}
        for block in blocks:
            values.update(parse_init(block or {}))
        cands = values.pop("candidates", None)
        out = cls(**values)
        if cands is not None:
            specs = tuple(
                CandidateSpec(c["k"], out.orientation if c["orientation"] is None else c["orientation"])
                for c in cands
            )
            out = dataclasses.replace(out, candidates=specs)
        return out

    def to_dict(self):
        """The settings as an ``init`` block (JSON-ready)."""
        d = dataclasses.asdict(self)
        d["candidates"] = [{"k": c.k, "orientation": c.orientation} for c in self.candidates]
        return d

    def __post_init__(self):
        if self.directions not in DIRECTIONS:
            raise InputError(
                f"init directions must be one of {', '.join(DIRECTIONS)}, got {self.directions!r}"
            )


@dataclasses.dataclass
class Operators:
    """Reduced per-shape operators of the initial map's energy, at size k0.

    P : (k0, d) descriptor coefficients Phi^+ D. X : (d, k0, k0) multiplication
    operators (None when commutativity is off). Q : (d, k0, k0) orientation
    operators (None when the orientation term is off).
    """

    P: np.ndarray
    X: np.ndarray
    Q: np.ndarray


def fmap_operators(shape, k0, descriptor_step=5, orientation=True, commutativity=True):
    """The :class:`Operators` of a shape for initial maps of size k0.

    Sub-blocks ``[:k, :k]`` are the operators for any smaller size k. They are a
    property of the shape alone, so they are memoised on it (and stored in its
    cache entry): the largest size asked for is kept and smaller requests are
    sliced from it. ``orientation`` / ``commutativity`` False give None for Q / X.
    """
    sp_ = shape.spectrum
    k0 = min(int(k0), sp_.k)
    memo = shape.operators if shape.operators is not None else {}
    hit = memo.get(descriptor_step)
    if hit is None or hit.P.shape[0] < k0:
        E = sp_.evecs[:, :k0]
        D = shape.descriptors[:, ::descriptor_step]
        P = (E * sp_.mass[:, None]).T @ D
        X = multiplication_operators(E, sp_.mass, D)
        Q = orientation_operators(sp_.vertices, sp_.faces, E, D)
        memo[descriptor_step] = hit = Operators(P, X, Q)
        shape.operators = memo
    return Operators(
        hit.P[:k0],
        hit.X[:, :k0, :k0] if commutativity else None,
        hit.Q[:, :k0, :k0] if orientation else None,
    )


def energy_operators(shape, k0, descriptor_step=5, orientation=True, commutativity=True, distances=None):
    """The :class:`Operators` of the initial map's energy: :func:`fmap_operators`, and with
    ``distances`` ((n, L) :func:`sfop.landmarks.landmark_distances` of this shape's
    vertices) those of the distances appended as descriptors, scaled to weigh
    :data:`sfop.constants.LANDMARK_WEIGHT` times the WKS descriptors together."""
    base = fmap_operators(shape, k0, descriptor_step, orientation, commutativity)
    if distances is None:
        return base
    sp_ = shape.spectrum
    k0 = base.P.shape[0]
    E = sp_.evecs[:, :k0]
    D = distances * landmark_scale(base.P.shape[1], distances.shape[1])
    P = (E * sp_.mass[:, None]).T @ D

    def cat(O, make):
        return None if O is None else np.concatenate([O, make()])

    return Operators(
        np.concatenate([base.P, P], axis=1),
        cat(base.X, lambda: multiplication_operators(E, sp_.mass, D)),
        cat(base.Q, lambda: orientation_operators(sp_.vertices, sp_.faces, E, D)),
    )


def _uses_commutativity(weights):
    return bool(weights.get("commutativity", DEFAULT_WEIGHTS["commutativity"]))


def initial_fmap(
    shape_a,
    shape_b,
    k0=30,
    descriptor_step=5,
    weights=None,
    orientation=1.0,
    operators=None,
    terms_cache=None,
    landmarks=None,
):
    """Descriptor-preserving functional map (k0, k0) between two prepared shapes.

    Uses every ``descriptor_step``-th WKS descriptor; ``orientation`` is the weight
    of the orientation term, its sign the orientation wanted (+ preserving,
    - reversing, 0 drops the term). ``operators``: precomputed
    ``(fmap_operators(a), fmap_operators(b))`` of size >= k0; ``terms_cache``:
    a dict memoising the energy's terms per (k0, sign, orientation used).
    ``landmarks``: :class:`sfop.landmarks.Landmarks` of the two shapes (working meshes),
    whose distances join the descriptors (:func:`energy_operators`).
    """
    spec_a, spec_b = shape_a.spectrum, shape_b.spectrum
    k0 = min(k0, spec_a.k, spec_b.k)
    w = dict(weights or {})
    w["orientation"] = abs(orientation)
    if operators is None:
        use_comm = _uses_commutativity(w)
        la, lb = (None, None) if landmarks is None else landmarks.distances(spec_a, spec_b)
        operators = (
            energy_operators(shape_a, k0, descriptor_step, bool(orientation), use_comm, la),
            energy_operators(shape_b, k0, descriptor_step, bool(orientation), use_comm, lb),
        )
    oa, ob = operators

    def cut(O):
        return None if O is None else O[:, :k0, :k0]

    sign = float(np.sign(orientation) or 1.0)
    key = (k0, sign, bool(orientation))
    terms = None if terms_cache is None else terms_cache.get(key)
    if terms is None:
        terms = fmap_terms(
            spec_a.evals[:k0],
            spec_b.evals[:k0],
            oa.P[:k0],
            ob.P[:k0],
            cut(oa.X),
            cut(ob.X),
            cut(oa.Q) if orientation else None,
            cut(ob.Q) if orientation else None,
            orientation_sign=sign,
        )
        if terms_cache is not None:
            terms_cache[key] = terms
    return solve_fmap(terms, w, shape=(k0, k0))


def orthogonality_defect(C):
    """||C^T C - I||_F / sqrt(k): 0 for an area-preserving (isometric) map."""
    return float(np.linalg.norm(C.T @ C - np.eye(C.shape[1])) / np.sqrt(C.shape[1]))


def orientation_ratio(C, Qa, Qb):
    """E+ / (E+ + E-), E+- = sum_f ||C Qb_f -+ Qa_f C||^2: below 1/2 when C preserves orientation."""
    k = min(C.shape[0], Qa.shape[1])
    C = C[:k, :k]
    CQ = np.einsum("ij,fjk->fik", C, Qb[:, :k, :k])
    QC = np.einsum("fij,jk->fik", Qa[:, :k, :k], C)
    plus, minus = np.sum((CQ - QC) ** 2), np.sum((CQ + QC) ** 2)
    return float(plus / (plus + minus))


def point_map(C, shape_a, shape_b, targets=None, nn_method="auto"):
    """Point map of a functional map C (coefficients on b -> on a): dense (n_a,),
    or with ``targets=(idx_a, idx_b)`` for the vertices idx_a only, searched among idx_b."""
    spec_a, spec_b = shape_a.spectrum, shape_b.spectrum
    if targets is None:
        return pointmap_from_fmap(C, spec_a.evecs, spec_b.evecs, method=nn_method)
    ta, tb = targets
    return tb[pointmap_from_fmap(C, spec_a.evecs[ta], spec_b.evecs[tb], method=nn_method)]


@dataclasses.dataclass
class Candidate:
    """A solved and briefly refined candidate initial map, with its scores.

    k0, orientation : the candidate's size and signed orientation weight.
    flipped : its refined map has the wrong orientation (see :func:`rank_initial_maps`).
    defect : :func:`orthogonality_defect` of the refined map (lower is more isometric).
    score : :class:`sfop.score.MapScore` of the refined map of the samples (each standing
        for the area nearest to it); None for a self-map.
    C0 : (k0, k0) the initial functional map. C : (100, 100) the briefly refined one.
    misses : landmarks its refined map sends away from their partners
        (:func:`sfop.landmarks.landmark_misses`; 0 without landmarks).
    """

    k0: int
    orientation: float
    flipped: bool
    defect: float
    C0: np.ndarray
    C: np.ndarray
    misses: int = 0
    score: MapScore = None


def rank_initial_maps(
    shape_a,
    shape_b,
    candidates,
    descriptor_step=5,
    weights=None,
    n_samples=None,
    nn_method="auto",
    reversing=False,
    landmarks=None,
):
    """Solve and briefly refine several initial functional maps; rank them without ground truth.

    candidates : :class:`CandidateSpec` (or (k0, orientation) pairs). Each is
    solved exactly, refined briefly on ``n_samples`` (default
    :data:`sfop.constants.PROBE_SAMPLES`) farthest-point samples and scored:
    maps that preserve orientation (:func:`orientation_ratio` below 1/2) rank
    first, then the lowest orthogonality defect; each also carries the
    :class:`sfop.score.MapScore` of its samples' map (``score``, the contest's score,
    which :func:`to_refine` reads). With ``reversing``, orientation-reversing maps
    rank first instead (for self-symmetries: the candidates' orientation weights
    should then be negative; no ``score``). With ``landmarks``
    (:class:`sfop.landmarks.Landmarks` of the two shapes' working meshes), their
    distances join the descriptors, and the maps that send fewest landmarks away from
    their partners rank first.

    Returns a list of :class:`Candidate`, best first (ties keep the given order).
    """
    candidates = [CandidateSpec(*c) if not isinstance(c, CandidateSpec) else c for c in candidates]
    spec_a, spec_b = shape_a.spectrum, shape_b.spectrum
    k0_max = min(max(c.k for c in candidates), spec_a.k, spec_b.k)
    w = dict(weights or {})
    use_comm = _uses_commutativity(w)
    la, lb = (None, None) if landmarks is None else landmarks.distances(spec_a, spec_b)
    ops = (
        energy_operators(shape_a, k0_max, descriptor_step, True, use_comm, la),
        energy_operators(shape_b, k0_max, descriptor_step, True, use_comm, lb),
    )
    n_samples = n_samples or PROBE_SAMPLES
    samples = (shape_a.fps(n_samples), shape_b.fps(n_samples))
    probe = get_schedule(PROBE_SCHEDULE)
    ea, eb = (spec_a.evecs[samples[0]].astype(np.float32), spec_b.evecs[samples[1]].astype(np.float32))

    def sign_of(c):
        return float(np.sign(c.orientation) or 1.0), bool(c.orientation)

    # the energy's terms for every candidate size at once (nested blocks), per orientation sign
    cache = {}
    for sign, use_o in {sign_of(c) for c in candidates}:
        sizes = sorted({min(c.k, k0_max) for c in candidates if sign_of(c) == (sign, use_o)})
        nested = nested_fmap_terms(
            spec_a.evals,
            spec_b.evals,
            ops[0].P,
            ops[1].P,
            ops[0].X,
            ops[1].X,
            ops[0].Q if use_o else None,
            ops[1].Q if use_o else None,
            sizes=sizes,
            orientation_sign=sign,
        )
        cache.update({(k0, sign, use_o): t for k0, t in nested.items()})
    masks = {}  # the probes share their steps' masks
    area = None if reversing else sample_area(spec_a, samples[0])

    def solve_and_probe(c):
        C0 = initial_fmap(
            shape_a, shape_b, k0=c.k, weights=w, orientation=c.orientation, operators=ops, terms_cache=cache
        )
        ia, ib = samples
        p2p_s = ib[pointmap_from_fmap(C0, ea, eb, method=nn_method)]
        p2p_s, C = refine(
            p2p_s, spec_a, spec_b, probe, nn_method=nn_method, pairs=samples, dense=False, masks=masks
        )
        # a mirror-flipped map is as isometric as the right one: rank the candidates
        # that preserve orientation first, then by how isometric they are
        flipped = (orientation_ratio(C, ops[0].Q, ops[1].Q) > 0.5) != reversing
        misses = landmark_misses(spec_a, spec_b, C, landmarks, UNSURE_APART, nn_method)
        score = None if reversing else map_score(spec_a, spec_b, p2p_s, samples=ia, area=area)
        return Candidate(c.k, c.orientation, bool(flipped), orthogonality_defect(C), C0, C, misses, score)

    # one BLAS thread each, shared between processes (the same results) for meshes refined
    # densely; a larger process may cost more to fork than the ~0.2 s this saves (FAUST_r 080
    # -> 081 at 320K vertices: 157.8 s forked against 148.3 s in this process, one run each)
    small = max(spec_a.n_vertices, spec_b.n_vertices) <= SAMPLE_THRESHOLD
    ranked = share_small(solve_and_probe, candidates, processes=None if small else 1)
    ranked.sort(key=lambda r: (r.misses, r.flipped, r.defect))  # stable: ties keep the given order
    return ranked


def to_refine(ranked, refined, scored=True, margin=0.0):
    """The candidates of :func:`rank_initial_maps` (best first) that the contest refines:
    the ``refined`` best-ranked and, with ``scored``, after them the best-scored (fewest
    landmark misses, orientation kept, lowest ``score.value``) when it scores better than
    each of them by more than ``margin`` (the contest's: within it, scores are alike and
    the contest could not prefer it).

    The ranking's orthogonality defect measures the functional map; the score measures
    the samples' map as the contest will (a part torn from its place raises it), and
    the two disagree on pairs where the most isometric candidates share one wrong
    basin (TOSCA_r victoria2 -> victoria4: defects 0.240-0.243 at error 7.2, 0.248 at 2.5).
    """
    out = list(ranked[:refined])
    if not (scored and ranked and ranked[0].score is not None):
        return out

    def key(c, less=0.0):
        return (c.misses, c.flipped, c.score.value - less)

    best = min(ranked, key=key)
    if all(key(best) < key(c, margin) for c in out):
        out.append(best)
    return out
