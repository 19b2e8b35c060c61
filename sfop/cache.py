"""On-disk cache of prepared shapes, as flat arrays (:meth:`sfop.shape.Shape.to_arrays`).

An entry is keyed by a hash of the mesh content (vertex and face arrays; a point
cloud's points and normals) and of
every parameter that changes the result (k, WKS energies, Laplacian, cache
format), so a stale entry is never used. Entries are written to a temporary
file and renamed: racing writers or a killed process never leave a partial
entry. A corrupt or foreign file is reported as a warning and recomputed.
"""

import hashlib
import logging
import os
import tempfile

import numpy as np

log = logging.getLogger("sfop")

FORMAT = "sfop-shape-v6"  # v6: the spectrum in slices from 2,000 vertices (v5: small components left out)


def shape_key(V, F, k, n_energies, laplacian="auto", normals=None):
    """Hex digest identifying the prepared shape of (V, F) with these parameters.

    A point cloud has ``F`` None (or empty) and its ``normals`` (n, 3) where it has them,
    hashed at full precision: the normals decide its Laplacian and orientation."""
    h = hashlib.sha256()
    h.update(FORMAT.encode())
    F = np.zeros((0, 3)) if F is None else F
    arrays = [np.ascontiguousarray(V, dtype=np.float64), np.ascontiguousarray(F, dtype=np.int64)]
    if normals is not None:
        h.update(b"normals")
        arrays.append(np.ascontiguousarray(normals, dtype=np.float64))
    for arr in arrays:
        h.update(str(arr.shape).encode())
        h.update(arr.tobytes())
    h.update(f"k={int(k)};E={int(n_energies)};L={laplacian}".encode())
    return h.hexdigest()[:32]


def load(cache_dir, key, build=dict):
    """``build(arrays)`` of the entry for ``key``, or None (missing, corrupt or foreign entry).

    ``arrays`` maps each stored name to its array; ``build`` may raise any
    exception for arrays that do not fit together: the entry is then reported
    and None returned, so that the caller recomputes it.
    """
    path = os.path.join(cache_dir, key + ".npz")
    if not os.path.exists(path):
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["format"]) != FORMAT or str(z["key"]) != key:
                raise ValueError("foreign entry")
            return build({name: z[name] for name in z.files if name not in ("format", "key")})
    except Exception as exc:  # noqa: BLE001 - any unreadable entry is recomputed, never trusted
        log.warning(
            "cache entry %s is unreadable (%s); recomputing", path, str(exc)[:80] or type(exc).__name__
        )
        return None


def store(cache_dir, key, arrays):
    """Write ``arrays`` (name -> array or scalar) under ``key`` atomically."""
    os.makedirs(cache_dir, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix="." + key, suffix=".tmp", dir=cache_dir)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez(fh, format=FORMAT, key=key, **arrays)
        os.replace(tmp, os.path.join(cache_dir, key + ".npz"))
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
