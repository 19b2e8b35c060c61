"""Steps 0-2: a mesh made ready for matching (a :class:`Shape`), once per mesh.

:func:`prepare` reads and validates a mesh, repairs a working copy
(:mod:`sfop.repair`), computes its spectrum (:mod:`sfop.spectrum`), its WKS
descriptors, farthest-point samples and the per-shape operators of the initial
map (:func:`sfop.init.fmap_operators`), and keeps them in an optional on-disk
cache (:mod:`sfop.cache`), so that a shape matched many times is prepared once.
"""

import dataclasses
import logging
import os
import time

import numpy as np
from scipy.spatial import cKDTree

from . import cache, io
from .cloud import cloud_spectrum, outlying_points, validate_cloud
from .constants import (
    CONTEST_SAMPLES,
    DEFAULT_K,
    DEFAULT_SAMPLES,
    N_ENERGIES,
    PROBE_SAMPLES,
    SAMPLE_THRESHOLD,
)
from .descriptors import wks
from .errors import InputError, MeshError
from .geometry import first_copies
from .init import InitSettings, Operators, fmap_operators
from .parallel import jobs_count, parallel_map
from .repair import Repair, identity_repair, repair_mesh
from .sampling import farthest_point_sampling
from .spectrum import Spectrum, check_laplacian, spectrum

log = logging.getLogger("sfop")


@dataclasses.dataclass
class Shape:
    """A shape ready for matching: its spectrum and WKS descriptors (n, E).

    The spectrum lives on the working (repaired) mesh; ``repair`` maps its
    vertices to and from the input mesh's (see :mod:`sfop.repair`).

    samples : (s,) farthest-point samples of the working mesh, in sampling order.
    symmetry : (n,) the shape's self-symmetry map, computed when first needed
        (:func:`sfop.symmetry.symmetry_map`).
    turn : (n,) its half turn about its longest axis, computed when first needed
        (:func:`sfop.symmetry.shape_turn`).
    operators : descriptor step -> :class:`sfop.init.Operators` at the largest
        size asked for so far (see :func:`sfop.init.fmap_operators`).
    cache_entry : (folder, key) of the shape's entry in a cache (None: not cached);
        what is computed later for the shape (its self-symmetry) is kept beside it.
    cloud : a point cloud (its ``spectrum.faces`` are tangent fans, not a surface).
    """

    spectrum: Spectrum
    descriptors: np.ndarray
    name: str = "mesh"
    repair: Repair = None
    samples: np.ndarray = None
    symmetry: np.ndarray = None
    turn: np.ndarray = None
    operators: dict = None
    cache_entry: tuple = None
    cloud: bool = False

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
        if self.samples is None or len(self.samples) < n:
            # kept: every later request up to n is served from it (a collection's
            # shapes are asked for the contest's samples once per pair)
            self.samples = farthest_point_sampling(self.spectrum.vertices, n)
        return self.samples[:n]

    @property
    def n_input(self):
        """Vertex count of the input mesh (maps have one entry per input vertex)."""
        return self.repair.n_input

    def to_arrays(self):
        """The shape as a flat dict of arrays and strings (what the cache stores).

        The self-symmetry is not among them (it has an entry of its own, see
        :func:`sfop.symmetry.symmetry_map`); of the operators, the first descriptor
        step's.
        """
        s = self.spectrum
        out = dict(
            name=self.name,
            vertices=s.vertices,
            faces=s.faces,
            evals=s.evals,
            evecs=s.evecs,
            mass=s.mass,
            scale=s.scale,
            descriptors=self.descriptors,
            repair_nearest=self.repair.nearest,
            repair_original=self.repair.original,
            repair_notes="\n".join(self.repair.notes),
            samples=np.zeros(0, np.int64) if self.samples is None else self.samples,
        )
        if self.operators:
            step, ops = next(iter(self.operators.items()))
            out.update(op_step=step, op_P=ops.P, op_X=ops.X, op_Q=ops.Q)
        return out

    @classmethod
    def from_arrays(cls, z):
        """The inverse of :meth:`to_arrays`; ``ValueError`` when the arrays do not fit together."""
        spec = Spectrum(
            vertices=z["vertices"],
            faces=z["faces"],
            evals=z["evals"],
            evecs=z["evecs"],
            mass=z["mass"],
            scale=float(z["scale"]),
        )
        notes = str(z["repair_notes"])
        rep = Repair(
            nearest=z["repair_nearest"],
            original=z["repair_original"],
            notes=notes.split("\n") if notes else [],
        )
        ops = None
        if "op_step" in z:
            ops = {int(z["op_step"]): Operators(z["op_P"], z["op_X"], z["op_Q"])}
        shape = cls(
            spectrum=spec,
            descriptors=z["descriptors"],
            name=str(z["name"]),
            repair=rep,
            samples=z["samples"],
            operators=ops,
        )
        n = len(spec.vertices)
        if (
            spec.evecs.shape != (n, len(spec.evals))
            or len(rep.original) != n
            or (len(shape.samples) and not 0 <= shape.samples.min() <= shape.samples.max() < n)
            or (len(rep.nearest) and not 0 <= rep.nearest.min() <= rep.nearest.max() < n)
        ):
            raise ValueError("inconsistent arrays")
        for o in (shape.operators or {}).values():
            k0 = o.P.shape[0]
            if (
                k0 > len(spec.evals)
                or o.X.shape[1:] != (k0, k0)
                or o.Q.shape != o.X.shape
                or o.P.shape[1] != len(o.X)
            ):
                raise ValueError("inconsistent operators")
        return shape


@dataclasses.dataclass
class Surface:
    """A mesh or a point cloud, read and validated: what :func:`prepare_arrays` takes.

    vertices : (n, 3) float64, in input order. faces : (m, 3) int64, or None for a
    point cloud. normals : (n, 3) a point cloud's normals where given, else None.
    """

    vertices: np.ndarray
    faces: np.ndarray
    name: str = "mesh"
    normals: np.ndarray = None

    @property
    def is_cloud(self):
        return self.faces is None

    @property
    def n_input(self):
        return len(self.vertices)


def load_surface(mesh, name=None):
    """A :class:`Surface` from a path, a ``(V, F)`` pair or a ``(V, None)`` point cloud.

    Paths: meshes as :func:`sfop.io.read_mesh` reads them; a PLY without faces or an
    XYZ file is a point cloud (:func:`sfop.io.read_point_cloud`). Raises
    :class:`sfop.InputError` (one line) for anything else.
    """
    if isinstance(mesh, (str, os.PathLike)):
        V, F, N = io.read_surface(mesh)
        return Surface(V, F, name or os.fspath(mesh), N)
    name = name or "mesh"
    if not isinstance(mesh, (tuple, list)) or len(mesh) != 2:
        what = f"an array of shape {mesh.shape}" if hasattr(mesh, "shape") else type(mesh).__name__
        raise InputError(
            f"{name}: expected a mesh file path, a (V, F) pair of arrays, a (V, None) "
            f"point cloud or a prepared Shape, got {what}"
        )
    try:
        V = np.asarray(mesh[0], dtype=np.float64)
        F = None if mesh[1] is None else np.asarray(mesh[1])
    except (TypeError, ValueError):
        raise InputError(f"{name}: (V, F) must be numeric arrays") from None
    if F is None:
        validate_cloud(V, name=name)
        return Surface(V, None, name)
    if F.size and not np.issubdtype(F.dtype, np.integer):
        if not (np.issubdtype(F.dtype, np.number) and np.isfinite(F).all() and (F % 1 == 0).all()):
            raise InputError(f"{name}: faces must hold integer vertex indices, got {F.dtype}")
    io.validate_mesh(V, F, name=name)
    return Surface(V, F.astype(np.int64), name)


def prepare(
    mesh,
    k=None,
    n_energies=N_ENERGIES,
    name=None,
    k_default=DEFAULT_K,
    k_min=2,
    cache_dir=None,
    laplacian="auto",
):
    """Spectrum and descriptors of a mesh: a :class:`Shape`.

    mesh : a path, a (V, F) pair of arrays, or an existing :class:`Shape`
        (returned as is).
    k : eigenpairs (must be below the vertex count); None takes ``k_default``
        capped below the vertex count, but never below ``k_min``.
    cache_dir : optional folder of cached shapes (see :mod:`sfop.cache`).
    laplacian : "auto", "cotan" or "robust" (see :func:`sfop.spectrum.spectrum`).
    """
    if isinstance(mesh, Shape):
        return mesh
    check_laplacian(laplacian)
    return prepare_arrays(load_surface(mesh, name), k, n_energies, k_default, k_min, cache_dir, laplacian)


def prepare_arrays(
    surface, k=None, n_energies=N_ENERGIES, k_default=DEFAULT_K, k_min=2, cache_dir=None, laplacian="auto"
):
    """:func:`prepare` for a :class:`Surface` already read and validated (:func:`load_surface`).

    A point cloud is matched on its distinct points (repeated points share their
    first copy's map) with the point-cloud Laplacian (:mod:`sfop.cloud`); the
    ``laplacian`` option is for meshes.
    """
    work, hit = _working(surface, k, n_energies, k_default, k_min, cache_dir, laplacian)
    return hit if hit is not None else _build(work)


def prepare_all(
    surfaces,
    jobs=1,
    k=None,
    n_energies=N_ENERGIES,
    k_default=DEFAULT_K,
    k_min=2,
    cache_dir=None,
    laplacian="auto",
):
    """:func:`prepare_arrays` for each :class:`Surface`, up to ``jobs`` at once.

    jobs : an int >= 1, or "auto": as many as the BLAS threads allowed
        (``OMP_NUM_THREADS``, else the cores), at most one per shape. Shapes are
        prepared in forked processes that share the BLAS threads between them;
        the results are those of :func:`prepare_arrays` up to rounding. Cache hits
        are read here, without a process. Where processes cannot be forked
        (:func:`sfop.parallel.can_fork`: not Linux, or inside a daemonic worker) they
        are prepared one after the other.

    Returns a list of :class:`Shape`, in the order of ``surfaces``.
    """
    return [
        p.shape
        for p in prepare_timed(
            surfaces,
            jobs,
            k=k,
            n_energies=n_energies,
            k_default=k_default,
            k_min=k_min,
            cache_dir=cache_dir,
            laplacian=laplacian,
        )
    ]


@dataclasses.dataclass
class Prepared:
    """A prepared :class:`Shape` and the seconds its preparation took (read from the
    cache, or computed; in its worker process when there was one)."""

    shape: Shape
    seconds: float


@dataclasses.dataclass
class _Work:
    """A surface's working copy, ready for :func:`_build`."""

    surface: Surface
    vertices: np.ndarray
    faces: np.ndarray
    repair: Repair
    k: int
    n_energies: int
    laplacian: str
    cache_dir: str = None
    key: str = None


CLOUD_KEY = "cloud-sheets-outliers"  # a cloud's entries: same-sheet Laplacian, outliers left out
#                                      (entries made before either are not read)


def _working(surface, k, n_energies, k_default, k_min, cache_dir, laplacian):
    """(:class:`_Work`, the cached Shape or None): the working copy and the cache lookup."""
    V, F, name = surface.vertices, surface.faces, surface.name
    if surface.is_cloud:
        Vw, rep = _distinct_points(V, name)
        Fw = None
    else:
        Vw, Fw, rep = repair_mesh(V, F, name=name)
    if k is None:
        k = max(min(k_default, len(Vw) - 1), k_min)
    work = _Work(surface, Vw, Fw, rep, k, n_energies, laplacian, cache_dir)
    if cache_dir is None:
        return work, None
    if surface.is_cloud:
        work.key = cache.shape_key(V, None, k, n_energies, CLOUD_KEY, normals=surface.normals)
    else:
        work.key = cache.shape_key(V, F, k, n_energies, laplacian)
    hit = cache.load(cache_dir, work.key, Shape.from_arrays)
    if hit is not None:
        log.info("%s: spectrum from cache %s", name, work.key)
        hit.name, hit.cache_entry, hit.cloud = name, (cache_dir, work.key), surface.is_cloud
    return work, hit


def _build(work):
    """The :class:`Shape` of a working copy (spectrum, descriptors, samples, operators),
    stored in the cache when there is one."""
    surface, name, k = work.surface, work.surface.name, work.k
    if surface.is_cloud:
        N = None if surface.normals is None else surface.normals[work.repair.original]
        spec = cloud_spectrum(work.vertices, N, k=k, name=name)
    else:
        spec = spectrum(work.vertices, work.faces, k=k, name=name, laplacian_kind=work.laplacian)
    # the most a default match asks for: the refinement's samples above the threshold,
    # else the contest's (whose first PROBE_SAMPLES are the probes')
    n_fps = DEFAULT_SAMPLES if spec.n_vertices > SAMPLE_THRESHOLD else max(CONTEST_SAMPLES, PROBE_SAMPLES)
    shape = Shape(
        spectrum=spec,
        descriptors=wks(spec.evals, spec.evecs, spec.mass, work.n_energies),
        name=name,
        repair=work.repair,
        samples=farthest_point_sampling(spec.vertices, n_fps),
        cloud=surface.is_cloud,
    )
    # the initial map's per-shape operators, at the largest default candidate size
    init = InitSettings()
    fmap_operators(shape, max(c.k for c in init.candidates), init.descriptor_step)
    if work.key is not None:
        shape.cache_entry = (work.cache_dir, work.key)
        try:
            cache.store(work.cache_dir, work.key, shape.to_arrays())
        except OSError as exc:
            log.warning("%s: cannot write cache entry in %s (%s)", name, work.cache_dir, exc.strerror)
    return shape


def _timed_build(work):
    t = time.perf_counter()
    shape = _build(work)
    return Prepared(shape, time.perf_counter() - t)


def prepare_timed(
    surfaces,
    jobs=1,
    k=None,
    n_energies=N_ENERGIES,
    k_default=DEFAULT_K,
    k_min=2,
    cache_dir=None,
    laplacian="auto",
):
    """:func:`prepare_all`, each shape with its time: a list of :class:`Prepared`."""
    jobs_count(jobs, 1)  # checked before any work
    out, todo = [], []
    for surface in surfaces:
        t = time.perf_counter()
        work, hit = _working(surface, k, n_energies, k_default, k_min, cache_dir, laplacian)
        out.append(Prepared(hit, time.perf_counter() - t))
        if hit is None:
            todo.append((len(out) - 1, work))
    built = parallel_map(
        _timed_build,
        [w for _, w in todo],
        jobs_count(jobs, len(todo)),
        what=[w.surface.name for _, w in todo],
    )
    for (i, _), b in zip(todo, built, strict=True):
        out[i] = Prepared(b.shape, out[i].seconds + b.seconds)
    return out


def _distinct_points(V, name):
    """(points, :class:`Repair`): a cloud's working points. Each repeat is mapped as its
    first copy; each outlying point (:func:`sfop.cloud.outlying_points`) is left out
    and mapped as the working point nearest to it. Both are said once."""
    keep, index = first_copies(V)
    out = outlying_points(V[keep])
    if len(keep) == len(V) and not out.any():
        return V, identity_repair(len(V))
    notes = []
    if len(keep) < len(V):
        notes.append(f"{len(V) - len(keep)} repeated points share their first copy's map")
    if out.any():
        if out.all():
            raise MeshError(f"{name}: every point is off the surface the others sample")
        inner = np.flatnonzero(~out)
        position = np.full(len(keep), -1)
        position[inner] = np.arange(len(inner))
        position[out] = cKDTree(V[keep[inner]]).query(V[keep[out]])[1]
        keep, index = keep[inner], position[index]
        m = int(out.sum())
        notes.append(
            f"{m} outlying point{'s' if m > 1 else ''} (off the surface the others sample) "
            f"take{'' if m > 1 else 's'} the map of the point nearest to {'them' if m > 1 else 'it'}"
        )
    for note in notes:
        log.warning("%s: %s", name, note)
    return V[keep], Repair(nearest=index, original=keep, notes=notes)
