"""On-disk cache of prepared shapes (spectrum, descriptors, samples, repair, and
the initial map's per-shape operators).

An entry is keyed by a hash of the mesh content (vertex and face arrays) and of
every parameter that changes the result (k, WKS energies, cache format), so a
stale entry is never used. Entries are written to a temporary file and renamed:
racing writers or a killed process never leave a partial entry. A corrupt or
foreign file is detected, reported as a warning and recomputed.
"""
import hashlib
import logging
import os
import tempfile

import numpy as np

from .repair import Repair
from .spectrum import Spectrum

log = logging.getLogger("sfop")

FORMAT = "sfop-shape-v4"


def shape_key(V, F, k, n_energies, laplacian="auto"):
    """Hex digest identifying the prepared shape of (V, F) with these parameters."""
    h = hashlib.sha256()
    h.update(FORMAT.encode())
    for arr in (np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64)):
        h.update(str(arr.shape).encode())
        h.update(arr.tobytes())
    h.update(f"k={int(k)};E={int(n_energies)};L={laplacian}".encode())
    return h.hexdigest()[:32]


def load(cache_dir, key):
    """The cached Shape for ``key``, or None (missing, corrupt or foreign entry)."""
    from .pipeline import Shape
    path = os.path.join(cache_dir, key + ".npz")
    if not os.path.exists(path):
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["format"]) != FORMAT or str(z["key"]) != key:
                raise ValueError("foreign entry")
            spec = Spectrum(vertices=z["vertices"], faces=z["faces"], evals=z["evals"],
                            evecs=z["evecs"], mass=z["mass"], scale=float(z["scale"]))
            notes = str(z["repair_notes"])
            rep = Repair(nearest=z["repair_nearest"], original=z["repair_original"],
                         notes=notes.split("\n") if notes else [])
            ops = {int(z["op_step"]): (z["op_P"], z["op_X"], z["op_Q"])} if "op_step" in z.files else None
            shape = Shape(spectrum=spec, descriptors=z["descriptors"], name=str(z["name"]), repair=rep,
                          samples=z["samples"], operators=ops)
        n = len(spec.vertices)
        if (spec.evecs.shape != (n, len(spec.evals)) or len(rep.original) != n
                or (len(shape.samples) and not 0 <= shape.samples.min() <= shape.samples.max() < n)
                or (len(rep.nearest) and not 0 <= rep.nearest.min() <= rep.nearest.max() < n)):
            raise ValueError("inconsistent arrays")
        for P, X, Q in (shape.operators or {}).values():
            k0 = P.shape[0]
            if k0 > len(spec.evals) or X.shape[1:] != (k0, k0) or Q.shape != X.shape or P.shape[1] != len(X):
                raise ValueError("inconsistent operators")
        return shape
    except Exception as exc:  # any unreadable entry is recomputed, never trusted
        log.warning("cache entry %s is unreadable (%s); recomputing", path, str(exc)[:80] or type(exc).__name__)
        return None


def store(cache_dir, key, shape):
    """Write ``shape`` under ``key`` atomically."""
    os.makedirs(cache_dir, exist_ok=True)
    s = shape.spectrum
    ops = {}
    if shape.operators:
        step, (P, X, Q) = next(iter(shape.operators.items()))
        ops = dict(op_step=step, op_P=P, op_X=X, op_Q=Q)
    fd, tmp = tempfile.mkstemp(prefix="." + key, suffix=".tmp", dir=cache_dir)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, format=FORMAT, key=key, name=shape.name, vertices=s.vertices, faces=s.faces,
                     evals=s.evals, evecs=s.evecs, mass=s.mass, scale=s.scale,
                     descriptors=shape.descriptors, repair_nearest=shape.repair.nearest,
                     repair_original=shape.repair.original, repair_notes="\n".join(shape.repair.notes),
                     samples=np.zeros(0, np.int64) if shape.samples is None else shape.samples, **ops)
        os.replace(tmp, os.path.join(cache_dir, key + ".npz"))
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
