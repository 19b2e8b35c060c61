"""The whole data flow: mesh -> spectrum -> descriptors -> initial map ->
filter-bank refinement -> point map.
"""
import dataclasses
import logging
import os
import time

import numpy as np

from . import io
from .descriptors import wks
from .errors import InputError
from .filters import get_schedule
from .fmap import (fmap_terms, multiplication_operators, nested_fmap_terms, orientation_operators,
                   solve_fmap)
from .pointmap import pointmap_from_fmap
from .refine import refine
from .repair import identity_repair, repair_mesh
from .sampling import farthest_point_sampling
from .symmetry import flip_region, map_stretch, orientation_field
from .spectrum import Spectrum, spectrum

log = logging.getLogger("sfop")

DEFAULT_K = 200
SAMPLE_THRESHOLD = 10000   # above this vertex count the refinement runs on samples
DEFAULT_SAMPLES = 5000     # ... this many per shape
PROBE_SAMPLES = 1000       # samples for the brief refinement of each candidate initial map
SYMMETRY_CANDIDATES = [(k, -o) for k in (6, 10, 15, 20, 30) for o in (1.0, 3.0)]
FLIP_SHARE = 0.03          # a mirrored part above this share of a's area is looked at; a
                           # correction is kept if it halves that share
FLIP_STRETCH = 0.97        # and if it shortens the image edges to this fraction at least
FLIP_ROUNDS = 2            # corrections in a row at most (a second part may be left)
BIDIR_STRETCH = 1.13       # directions "auto": match b -> a too when a -> b's stretch is above
DEFAULT_INIT = {"k": 30, "descriptor_step": 5, "orientation": 1.0, "weights": {},
                "directions": "auto", "refined": 2,
                # robust initialisation: 8 candidate initial maps, chosen without ground truth
                "candidates": [{"k": k, "orientation": o} for k in (20, 30, 40, 50) for o in (0.3, 3.0)]}


@dataclasses.dataclass
class Shape:
    """A shape ready for matching: its spectrum and WKS descriptors (n, E).

    The spectrum lives on the working (repaired) mesh; ``repair`` maps its
    vertices to and from the input mesh's (see :mod:`sfop.repair`).
    """
    spectrum: Spectrum
    descriptors: np.ndarray
    name: str = "mesh"
    repair: object = None
    samples: np.ndarray = None
    symmetry: np.ndarray = None   # self-symmetry map, computed when first needed
    operators: dict = None        # descriptor_step -> (P, X, Q) of fmap_operators, largest k0

    def __post_init__(self):
        if self.repair is None:
            self.repair = identity_repair(self.spectrum.n_vertices)

    def fps(self, n):
        """The first ``n`` farthest-point samples of the (working) mesh.

        Farthest-point sampling is greedy and deterministic, so the first n of a
        longer run are the n-sample result: ``samples``, stored at prepare time,
        serves every smaller request.
        """
        n = min(int(n), self.spectrum.n_vertices)
        if self.samples is not None and len(self.samples) >= n:
            return self.samples[:n]
        return farthest_point_sampling(self.spectrum.vertices, n)

    @property
    def n_input(self):
        """Vertex count of the input mesh (maps have one entry per input vertex)."""
        return self.repair.n_input


@dataclasses.dataclass
class MatchResult:
    """Output of :func:`match`.

    p2p : (n_a,) int64, the vertex of b matched to each vertex of a.
    fmap : (k, k) the final functional map (coefficients on b -> on a).
    fmap_init : (k0, k0) the initial functional map (None when p2p_init was given;
        the transpose of b -> a's when the winning hypothesis came from that direction).
    timings : dict stage name -> seconds.
    p2p_init : (n_a,) int64, the point map the refinement of the winning hypothesis
        started from (input vertices), to refine the same start with another
        schedule (``match(..., p2p_init=result.p2p_init)``); None when the
        refinement ran on samples (its start is then a map of the samples only).
    """
    p2p: np.ndarray
    fmap: np.ndarray
    fmap_init: np.ndarray
    timings: dict
    p2p_init: np.ndarray = None


def prepare(mesh, k=None, n_energies=100, name=None, k_default=DEFAULT_K, k_min=2, cache_dir=None,
            laplacian="auto"):
    """Spectrum and descriptors of a mesh.

    mesh : a path, a (V, F) tuple, or an existing :class:`Shape` (returned as is).
    k : eigenpairs (must be below the vertex count); None takes ``k_default``
        capped below the vertex count, but never below ``k_min``.
    cache_dir : optional folder of cached shapes (see :mod:`sfop.cache`).
    laplacian : "auto", "cotan" or "robust" (see :func:`sfop.spectrum.spectrum`).
    """
    if isinstance(mesh, Shape):
        return mesh
    if isinstance(mesh, (str, os.PathLike)):
        name = name or os.fspath(mesh)
        V, F = io.read_mesh(mesh)
    else:
        V, F = mesh
        V = np.asarray(V, dtype=np.float64)
        F = np.asarray(F, dtype=np.int64)
        name = name or "mesh"
        io.validate_mesh(V, F, name=name)
    Vw, Fw, rep = repair_mesh(V, F, name=name)
    if k is None:
        k = max(min(k_default, len(Vw) - 1), k_min)
    key = None
    if cache_dir is not None:
        from . import cache
        key = cache.shape_key(V, F, k, n_energies, laplacian)
        hit = cache.load(cache_dir, key)
        if hit is not None:
            log.info("%s: spectrum from cache %s", name, key)
            hit.name = name
            return hit
    spec = spectrum(Vw, Fw, k=k, name=name, laplacian_kind=laplacian)
    n_fps = DEFAULT_SAMPLES if spec.n_vertices > SAMPLE_THRESHOLD else PROBE_SAMPLES
    shape = Shape(spectrum=spec, descriptors=wks(spec.evals, spec.evecs, spec.mass, n_energies), name=name,
                  repair=rep, samples=farthest_point_sampling(spec.vertices, n_fps))
    # the initial map's per-shape operators, at the largest default candidate size
    fmap_operators(shape, max(c["k"] for c in DEFAULT_INIT["candidates"]), DEFAULT_INIT["descriptor_step"])
    if key is not None:
        try:
            cache.store(cache_dir, key, shape)
        except OSError as exc:
            log.warning("%s: cannot write cache entry in %s (%s)", name, cache_dir, exc.strerror)
    return shape


def fmap_operators(shape, k0, descriptor_step=5, orientation=True, commutativity=True):
    """Reduced operators of a shape for the initial map: P (k0, d), X and Q (d, k0, k0).

    Sub-blocks ``[:k, :k]`` are the operators for any smaller size k. They are a
    property of the shape alone, so they are memoised on it (and stored in its
    cache entry, see :func:`prepare`): the largest size asked for is kept and
    smaller requests are sliced from it. ``orientation`` / ``commutativity``
    False return None for Q / X.
    """
    sp_ = shape.spectrum
    k0 = min(int(k0), sp_.k)
    memo = shape.operators if shape.operators is not None else {}
    hit = memo.get(descriptor_step)
    if hit is None or hit[0].shape[0] < k0:
        E = sp_.evecs[:, :k0]
        D = shape.descriptors[:, ::descriptor_step]
        P = (E * sp_.mass[:, None]).T @ D
        X = multiplication_operators(E, sp_.mass, D)
        Q = orientation_operators(sp_.vertices, sp_.faces, E, D)
        memo[descriptor_step] = hit = (P, X, Q)
        shape.operators = memo
    P, X, Q = hit
    return (P[:k0], X[:, :k0, :k0] if commutativity else None,
            Q[:, :k0, :k0] if orientation else None)


def initial_fmap(shape_a, shape_b, k0=30, descriptor_step=5, weights=None, orientation=1.0,
                 operators=None, terms_cache=None):
    """Descriptor-preserving functional map (k0, k0) between two prepared shapes.

    Uses every ``descriptor_step``-th WKS descriptor; ``orientation`` is the weight
    of the orientation term, its sign the orientation wanted (+ preserving,
    - reversing, 0 drops the term). ``operators``: precomputed
    ``(fmap_operators(a), fmap_operators(b))`` of size >= k0.
    """
    sa, sb = shape_a.spectrum, shape_b.spectrum
    k0 = min(k0, sa.k, sb.k)
    w = dict(weights or {})
    w["orientation"] = abs(orientation)
    if operators is None:
        operators = (fmap_operators(shape_a, k0, descriptor_step, bool(orientation),
                                    bool(w.get("commutativity", 0.1))),
                     fmap_operators(shape_b, k0, descriptor_step, bool(orientation),
                                    bool(w.get("commutativity", 0.1))))
    (Pa, Xa, Qa), (Pb, Xb, Qb) = operators
    cut = (lambda O: None if O is None else O[:, :k0, :k0])
    sign = float(np.sign(orientation) or 1.0)
    key = (k0, sign, bool(orientation))
    terms = None if terms_cache is None else terms_cache.get(key)
    if terms is None:
        terms = fmap_terms(sa.evals[:k0], sb.evals[:k0], Pa[:k0], Pb[:k0], cut(Xa), cut(Xb),
                           cut(Qa) if orientation else None, cut(Qb) if orientation else None,
                           orientation_sign=sign)
        if terms_cache is not None:
            terms_cache[key] = terms
    return solve_fmap(terms, w, shape=(k0, k0))


PROBE = {"name": "probe", "stages": [{"family": "zoomout", "sizes": {"start": 20, "stop": 100, "step": 10}}]}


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


def rank_initial_maps(shape_a, shape_b, candidates, descriptor_step=5, weights=None,
                      n_samples=None, nn_method="auto", reversing=False):
    """Solve and briefly refine several initial functional maps; rank them without ground truth.

    Each candidate (k0, orientation weight) is solved exactly, refined briefly on
    ``n_samples`` (default 1,000) farthest-point samples (ZoomOut 20 -> 100) and scored: maps
    that preserve orientation (:func:`orientation_ratio` below 1/2) rank first,
    then the lowest orthogonality defect. With ``reversing``, orientation-reversing
    maps rank first instead (for self-symmetries: the candidates' orientation
    weights should then be negative).

    Returns a list of dicts, best first, one per candidate: ``k0``, ``orientation``,
    ``flipped`` (bool), ``defect`` (float), ``C0`` (k0, k0) the initial map and ``C``
    (100, 100) its briefly refined map.
    """
    sa, sb = shape_a.spectrum, shape_b.spectrum
    kmax = min(max(c[0] for c in candidates), sa.k, sb.k)
    w = dict(weights or {})
    use_comm = bool(w.get("commutativity", 0.1))
    ops = (fmap_operators(shape_a, kmax, descriptor_step, True, use_comm),
           fmap_operators(shape_b, kmax, descriptor_step, True, use_comm))
    n_samples = n_samples or PROBE_SAMPLES
    samples = (shape_a.fps(n_samples), shape_b.fps(n_samples))
    probe = get_schedule(PROBE)
    ea, eb = (sa.evecs[samples[0]].astype(np.float32), sb.evecs[samples[1]].astype(np.float32))
    ranked, cache = [], {}
    # the energy's terms for every candidate size at once (nested blocks), per orientation sign
    Xa, Xb = ops[0][1], ops[1][1]
    for sign, use_o in {(float(np.sign(o) or 1.0), bool(o)) for _, o in candidates}:
        sizes = sorted({min(k0, kmax) for k0, o in candidates
                        if (float(np.sign(o) or 1.0), bool(o)) == (sign, use_o)})
        nested = nested_fmap_terms(sa.evals, sb.evals, ops[0][0], ops[1][0], Xa, Xb,
                                   ops[0][2] if use_o else None, ops[1][2] if use_o else None,
                                   sizes=sizes, orientation_sign=sign)
        cache.update({(k0, sign, use_o): t for k0, t in nested.items()})
    for k0, orient in candidates:
        C0 = initial_fmap(shape_a, shape_b, k0=k0, weights=w, orientation=orient, operators=ops,
                          terms_cache=cache)
        ia, ib = samples
        p2p_s = ib[pointmap_from_fmap(C0, ea, eb, method=nn_method)]
        _, C = refine(p2p_s, sa, sb, probe, nn_method=nn_method, samples=samples, dense=False)
        # a mirror-flipped map is as isometric as the right one: rank the candidates
        # that preserve orientation first, then by how isometric they are
        flipped = (orientation_ratio(C, ops[0][2], ops[1][2]) > 0.5) != reversing
        ranked.append({"k0": k0, "orientation": orient, "flipped": bool(flipped),
                       "defect": orthogonality_defect(C), "C0": C0, "C": C})
    ranked.sort(key=lambda r: (r["flipped"], r["defect"]))   # stable: ties keep the given order
    return ranked


def select_initial_map(shape_a, shape_b, candidates, descriptor_step=5, weights=None,
                       n_samples=None, nn_method="auto", targets=None, reversing=False):
    """The best of several initial functional maps (see :func:`rank_initial_maps`).

    Returns ``(C0, p2p, scores)``: the winner's initial map, its briefly refined
    point map (dense, or with ``targets=(idx_a, idx_b)`` for the vertices idx_a
    only, searched among idx_b), and the list of (k0, orientation, flipped,
    defect) in the candidates' order.
    """
    ranked = rank_initial_maps(shape_a, shape_b, candidates, descriptor_step, weights,
                               n_samples, nn_method, reversing)
    best = ranked[0]
    scores = [next((r["k0"], r["orientation"], r["flipped"], r["defect"]) for r in ranked
                   if (r["k0"], r["orientation"]) == (k0, o)) for k0, o in candidates]
    return best["C0"], _map_of(best["C"], shape_a, shape_b, targets, nn_method), scores


def _map_of(C, shape_a, shape_b, targets=None, nn_method="auto"):
    """Point map of a functional map: dense, or for targets=(idx_a, idx_b) among idx_b."""
    sa, sb = shape_a.spectrum, shape_b.spectrum
    if targets is None:
        return pointmap_from_fmap(C, sa.evecs, sb.evecs, method=nn_method)
    ta, tb = targets
    return tb[pointmap_from_fmap(C, sa.evecs[ta], sb.evecs[tb], method=nn_method)]


def symmetry_map(shape, nn_method="auto"):
    """Intrinsic self-symmetry of a shape (n,) (left/right for a body), memoised on it.

    The orientation-reversing self map chosen by :func:`select_initial_map`
    among :data:`SYMMETRY_CANDIDATES` (smaller spectral sizes than for a pair: on
    FAUST_r the pair pool finds the mirror of 15 of 20 shapes, this one 18). On a
    shape with no such symmetry it is just the least bad reversing map; callers
    must check what they gain from it.
    """
    if shape.symmetry is None:
        _, S, _ = select_initial_map(shape, shape, SYMMETRY_CANDIDATES, nn_method=nn_method,
                                     reversing=True)
        shape.symmetry = S
    return shape.symmetry


def correct_flips(shape_a, shape_b, p2p, schedule, nn_method="auto", samples=None,
                  share=FLIP_SHARE, stretch=FLIP_STRETCH):
    """Undo a partial left/right flip of a refined map (working-mesh indices).

    Where the :func:`sfop.symmetry.orientation_field` of ``p2p`` is negative on
    more than ``share`` of a's area, two candidates replace the map there: composed
    with b's self-symmetry after it, or with a's before it. Each is refined with
    ``schedule`` and measured again. The least mirrored candidate replaces the map
    if it is mirrored on at most half of the area the input was, and if its
    :func:`sfop.symmetry.map_stretch` is at most ``stretch`` times the input's. The last test tells a real flip from a part that is only
    mirrored within itself (a foot or a hand reversed in place, a small error):
    undoing a flip removes the seam where the map jumped from one side to the
    other, so the image edges get shorter; "correcting" a part mirrored in place
    sends it to the other side and opens such a seam.

    Returns ``(p2p, C or None, info)``; info holds the shares measured and
    ``corrected_with`` ("a", "b" or "none").
    """
    sa, sb = shape_a.spectrum, shape_b.spectrum
    R, base = flip_region(orientation_field(sa, sb, p2p), sa.mass)
    info = {"mirrored_share": base, "corrected_with": "none"}
    if base <= share:
        return p2p, None, info
    best = (0.5 * base, p2p, None, "none")
    base_stretch = map_stretch(sa, sb, p2p)
    for side in ("b", "a"):
        q = p2p.copy()
        if side == "b":
            q[R] = symmetry_map(shape_b, nn_method)[p2p[R]]
        else:
            q[R] = p2p[symmetry_map(shape_a, nn_method)[R]]
        q, C = refine(q, sa, sb, schedule, nn_method=nn_method, samples=samples)
        _, s = flip_region(orientation_field(sa, sb, q), sa.mass)
        info[f"mirrored_share_{side}"] = s
        info[f"stretch_ratio_{side}"] = map_stretch(sa, sb, q) / base_stretch
        if s <= best[0] and info[f"stretch_ratio_{side}"] <= stretch:
            best = (s, q, C, side)
        if best[3] == side and s <= 0.2 * share:
            break   # clean enough: the other side's symmetry is not needed
    if best[3] == "none":
        log.info("mirrored part on %.1f%% of the source's area; no symmetric correction "
                 "helps (mirrored %s, stretch ratio %s)", 100 * base,
                 "/".join(f"{100 * v:.1f}%" for k_, v in info.items() if k_.startswith("mirrored_share_")),
                 "/".join(f"{v:.2f}" for k_, v in info.items() if k_.startswith("stretch_ratio_")))
    else:
        log.info("mirrored part on %.1f%% of the source's area; corrected with the symmetry "
                 "of %s: %.1f%% left", 100 * base, best[3], 100 * best[0])
    info["corrected_with"] = best[3]
    return best[1], best[2], info


def _refine_map(sa, sb, p2p, subset, schedule, nn_method, unflip, timings):
    """Refinement with ``schedule``, then the partial-flip correction: (dense p2p, C)."""
    t = time.perf_counter()
    p2p, C = refine(p2p, sa.spectrum, sb.spectrum, schedule, nn_method=nn_method, samples=subset)
    timings["refine"] = timings.get("refine", 0.0) + time.perf_counter() - t
    if unflip:
        t = time.perf_counter()
        for _ in range(FLIP_ROUNDS):
            p2p, C_fix, _ = correct_flips(sa, sb, p2p, schedule, nn_method=nn_method,
                                          samples=subset)
            if C_fix is None:
                break
            C = C_fix
        timings["unflip"] = timings.get("unflip", 0.0) + time.perf_counter() - t
    return p2p, C


def _best_hypothesis(sa, sb, cands, params, subset, run):
    """Refine the best-ranked initial maps of one or both directions; keep the smoothest.

    The ``params["refined"]`` best candidates of :func:`rank_initial_maps` for a -> b
    and, depending on ``params["directions"]``, for b -> a (each turned into a map
    a -> b through its transposed functional map) are each fully refined a -> b.
    "both" always matches in the two directions, "forward" never in the reverse
    one, "auto" (default) only when the best a -> b map is suspect: flipped, or a
    stretch above :data:`BIDIR_STRETCH`. The winner preserves orientation (its
    final map's :func:`orientation_ratio` below 1/2) and, among those, has the
    lowest :func:`sfop.symmetry.map_stretch`: a map that sends a part of a to the wrong
    place tears it from its neighbours, which lengthens the image edges.
    Returns ``(p2p, C, C0, start)`` on a's working mesh; C0 is the winner's initial
    map (transposed when it came from b -> a: for a near-isometry, the inverse) and
    ``start`` the point map a -> b its last refinement started from.
    """
    timings, nn_method = run["timings"], run["nn_method"]
    n_best = int(params.get("refined", 1))
    kq = min(max(k0 for k0, _ in cands), sa.spectrum.k, sb.spectrum.k)
    ops = (fmap_operators(sa, kq, params["descriptor_step"])[2],
           fmap_operators(sb, kq, params["descriptor_step"])[2])
    mode = params.get("directions", "auto")
    directions = [(sa, sb), (sb, sa)]
    best = None
    for reverse, (X, Y) in enumerate(directions):
        if reverse and (mode == "forward" or (mode == "auto" and not best[0][0]
                                              and best[0][1] <= BIDIR_STRETCH)):
            break
        t = time.perf_counter()
        ranked = rank_initial_maps(X, Y, cands, params["descriptor_step"], params["weights"],
                                   nn_method=nn_method)
        timings["init"] = timings.get("init", 0.0) + time.perf_counter() - t
        for r in ranked[:n_best]:
            # a b -> a hypothesis starts a -> b from its transposed functional map
            # (for a near-isometry, the inverse map's)
            t = time.perf_counter()
            start = _map_of(r["C"].T if reverse else r["C"], sa, sb, subset, nn_method)
            timings["init"] += time.perf_counter() - t
            p2p, C = _refine_map(sa, sb, start, subset, **run)
            score = (orientation_ratio(C, *ops) > 0.5, map_stretch(sa.spectrum, sb.spectrum, p2p))
            log.info("hypothesis %s k0=%d orientation=%g: %s, stretch %.3f",
                     "b->a" if reverse else "a->b", r["k0"], r["orientation"],
                     "flipped" if score[0] else "orientation kept", score[1])
            if best is None or score < best[0]:
                best = (score, p2p, C, r["C0"].T if reverse else r["C0"], start)
    return best[1:]


def match(a, b, filters="default", k=None, init=None, nn_method="auto", cache_dir=None,
          samples="auto", p2p_init=None, laplacian="auto", unflip=True):
    """Match mesh a to mesh b.

    Parameters
    ----------
    a, b : path, (V, F) tuple or :class:`Shape`.
    filters : preset name, JSON path, dict or :class:`sfop.filters.Schedule`.
    k : eigenpairs to compute (default: 200, or what the schedule needs if more,
        capped below the vertex count). Spectral sizes above k are clipped to k.
    init : dict overriding the schedule's ``init`` block (keys ``k``,
        ``descriptor_step``, ``weights``, ``orientation``, ``candidates``).
    cache_dir : optional folder of cached spectra (``sfop prepare``).
    laplacian : "auto" (cotangent, robust where it is not valid), "cotan", "robust".
    samples : refinement on farthest-point samples: an int (0: dense), or
        "auto" (5,000 samples when a mesh has more than 10,000 vertices). The
        final point map is always dense.
    p2p_init : optional (n_a,) initial point map a -> b (from landmarks, another
        method, or :func:`select_initial_map`); skips the initial-map step.
    unflip : look for a partly mirrored map after refinement and correct it
        (:func:`correct_flips`); costs nothing when the map is consistent.

    Meshes with repairable defects (see :func:`sfop.repair.repair_mesh`) are
    matched on their working copies; ``p2p`` and ``p2p_init`` always index the
    input vertices.

    Returns
    -------
    MatchResult
    """
    schedule = get_schedule(filters)
    timings = {}
    t0 = time.perf_counter()
    params = dict(DEFAULT_INIT)
    params.update(schedule.init)
    params.update(init or {})
    k0 = max([params["k"]] + [c["k"] for c in params.get("candidates") or []])
    need = max(schedule.k_max, k0, DEFAULT_K)
    shapes = []
    for label, mesh in (("a", a), ("b", b)):
        t = time.perf_counter()
        shapes.append(prepare(mesh, k=k, k_default=need, k_min=k0, cache_dir=cache_dir,
                              laplacian=laplacian))
        timings[f"spectrum_{label}"] = time.perf_counter() - t
    sa, sb = shapes
    kk = min(sa.spectrum.k, sb.spectrum.k)
    if schedule.k_max > kk:
        log.warning("%s: spectral sizes above k=%d are clipped to %d", schedule.name, kk, kk)
    if samples == "auto":
        big = max(sa.spectrum.n_vertices, sb.spectrum.n_vertices) > SAMPLE_THRESHOLD
        samples = DEFAULT_SAMPLES if big else 0
    if not isinstance(samples, (int, np.integer)) or isinstance(samples, bool) or samples < 0:
        raise InputError(f"samples must be 'auto' or a non-negative integer, got {samples!r}")
    t = time.perf_counter()
    subset = None
    if samples:
        subset = (sa.fps(samples), sb.fps(samples))
        log.info("refining on %d samples per shape", len(subset[0]))
    timings["sampling"] = time.perf_counter() - t
    t = time.perf_counter()
    cands = params.get("candidates")
    run = dict(schedule=schedule, nn_method=nn_method, unflip=unflip, timings=timings)
    if p2p_init is not None:
        p2p = np.asarray(p2p_init, dtype=np.int64)
        if p2p.shape != (sa.n_input,) or p2p.min() < 0 or p2p.max() >= sb.n_input:
            raise InputError(f"p2p_init must hold one vertex of b (0..{sb.n_input - 1}) "
                             f"per vertex of a ({sa.n_input})")
        p2p = sb.repair.nearest[p2p[sa.repair.original]]
        if subset is not None:
            p2p = p2p[subset[0]]          # on the samples of a, as refine expects
        C0, start = None, p2p
        timings["init"] = time.perf_counter() - t
        p2p, C = _refine_map(sa, sb, p2p, subset, **run)
    elif cands:
        cands = [(c["k"], c.get("orientation", params["orientation"])) for c in cands]
        p2p, C, C0, start = _best_hypothesis(sa, sb, cands, params, subset, run)
    else:
        C0 = initial_fmap(sa, sb, k0=params["k"], descriptor_step=params["descriptor_step"],
                          weights=params["weights"], orientation=params["orientation"])
        start = p2p = _map_of(C0, sa, sb, subset, nn_method)
        timings["init"] = time.perf_counter() - t
        p2p, C = _refine_map(sa, sb, p2p, subset, **run)
    p2p = sa.repair.pull_map(p2p, sb.repair)
    start = sa.repair.pull_map(start, sb.repair) if subset is None else None
    timings["total"] = time.perf_counter() - t0
    return MatchResult(p2p=p2p, fmap=C, fmap_init=C0, timings=timings, p2p_init=start)
