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
from .fmap import descriptor_fmap, multiplication_operators, orientation_operators
from .pointmap import pointmap_from_fmap
from .refine import refine
from .spectrum import Spectrum, spectrum

log = logging.getLogger("sfop")

DEFAULT_K = 200
DEFAULT_INIT = {"k": 30, "descriptors": 100, "descriptor_step": 5, "orientation": 1.0,
                "weights": {}}


@dataclasses.dataclass
class Shape:
    """A shape ready for matching: its spectrum and WKS descriptors (n, E)."""
    spectrum: Spectrum
    descriptors: np.ndarray
    name: str = "mesh"


@dataclasses.dataclass
class MatchResult:
    """Output of :func:`match`.

    p2p : (n_a,) int64, the vertex of b matched to each vertex of a.
    fmap : (k, k) the final functional map (coefficients on b -> on a).
    fmap_init : (k0, k0) the initial functional map.
    timings : dict stage name -> seconds.
    """
    p2p: np.ndarray
    fmap: np.ndarray
    fmap_init: np.ndarray
    timings: dict


def prepare(mesh, k=None, n_energies=100, name=None, k_default=DEFAULT_K, k_min=2):
    """Spectrum and descriptors of a mesh.

    mesh : a path, a (V, F) tuple, or an existing :class:`Shape` (returned as is).
    k : eigenpairs (must be below the vertex count); None takes ``k_default``
        capped below the vertex count, but never below ``k_min``.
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
    if k is None:
        k = max(min(k_default, len(V) - 1), k_min)
    spec = spectrum(V, F, k=k, name=name)
    return Shape(spectrum=spec, descriptors=wks(spec.evals, spec.evecs, spec.mass, n_energies), name=name)


def initial_fmap(shape_a, shape_b, k0=30, descriptor_step=5, weights=None, orientation=1.0):
    """Descriptor-preserving functional map (k0, k0) between two prepared shapes.

    Uses every ``descriptor_step``-th WKS descriptor; ``orientation`` is the sign
    of the orientation term (+1 preserving, -1 reversing, 0 to drop it).
    """
    sa, sb = shape_a.spectrum, shape_b.spectrum
    k0 = min(k0, sa.k, sb.k)
    Da = shape_a.descriptors[:, ::descriptor_step]
    Db = shape_b.descriptors[:, ::descriptor_step]
    Pa = (sa.evecs[:, :k0] * sa.mass[:, None]).T @ Da
    Pb = (sb.evecs[:, :k0] * sb.mass[:, None]).T @ Db
    w = dict(weights or {})
    Xa = Xb = Qa = Qb = None
    if w.get("commutativity", 0.1):
        Xa = multiplication_operators(sa.evecs[:, :k0], sa.mass, Da)
        Xb = multiplication_operators(sb.evecs[:, :k0], sb.mass, Db)
    if orientation:
        Qa = orientation_operators(sa.vertices, sa.faces, sa.evecs[:, :k0], Da)
        Qb = orientation_operators(sb.vertices, sb.faces, sb.evecs[:, :k0], Db)
        w.setdefault("orientation", abs(orientation))
    return descriptor_fmap(sa.evals[:k0], sb.evals[:k0], Pa, Pb, Xa, Xb, Qa, Qb,
                           weights=w, orientation_sign=float(np.sign(orientation) or 1.0))


def match(a, b, filters="default", k=None, init=None, nn_method="auto"):
    """Match mesh a to mesh b.

    Parameters
    ----------
    a, b : path, (V, F) tuple or :class:`Shape`.
    filters : preset name, JSON path, dict or :class:`sfop.filters.Schedule`.
    k : eigenpairs to compute (default: what the schedule needs, at most 200 or
        below the vertex count). Spectral sizes above k are clipped to k.
    init : dict overriding the schedule's ``init`` block (keys ``k``,
        ``descriptor_step``, ``weights``, ``orientation``).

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
    k0 = params["k"]
    need = max(schedule.k_max, k0)
    shapes = []
    for label, mesh in (("a", a), ("b", b)):
        t = time.perf_counter()
        shapes.append(prepare(mesh, k=k, k_default=need, k_min=k0))
        timings[f"spectrum_{label}"] = time.perf_counter() - t
    sa, sb = shapes
    kk = min(sa.spectrum.k, sb.spectrum.k)
    if schedule.k_max > kk:
        log.warning("%s: spectral sizes above k=%d are clipped to %d", schedule.name, kk, kk)
    t = time.perf_counter()
    C0 = initial_fmap(sa, sb, k0=params["k"], descriptor_step=params["descriptor_step"],
                      weights=params["weights"], orientation=params["orientation"])
    p2p = pointmap_from_fmap(C0, sa.spectrum.evecs, sb.spectrum.evecs, method=nn_method)
    timings["init"] = time.perf_counter() - t
    t = time.perf_counter()
    p2p, C = refine(p2p, sa.spectrum, sb.spectrum, schedule, nn_method=nn_method)
    timings["refine"] = time.perf_counter() - t
    timings["total"] = time.perf_counter() - t0
    return MatchResult(p2p=p2p, fmap=C if C is not None else C0, fmap_init=C0, timings=timings)
