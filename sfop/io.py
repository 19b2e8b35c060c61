"""Step 0 and the last step of the data flow: read meshes, write maps.

Meshes are read *without* merging or reordering vertices (maps are by vertex
index). OFF and OBJ have readers of their own that report the offending line;
PLY and STL go through trimesh. Every reader returns ``V`` (n, 3) float64 and
``F`` (m, 3) int64, and every mesh passes :func:`validate_mesh` once.

Outputs are written atomically: to a temporary file in the target directory,
then renamed, so a failed run never leaves a partial or clobbered file.
"""

import logging
import os
import tempfile

import numpy as np

from .errors import InputError, MeshError
from .geometry import face_areas, first_copies, prescale

log = logging.getLogger("sfop")

MESH_EXTENSIONS = (".off", ".obj", ".ply", ".stl")
CLOUD_EXTENSIONS = (".ply", ".xyz")  # a PLY without faces is a point cloud


def read_mesh(path, validate=True):
    """Read a triangle mesh from an OFF, OBJ, PLY or STL file.

    Parameters
    ----------
    path : str or path-like
    validate : run :func:`validate_mesh` (default); False only parses.

    Returns
    -------
    V : (n, 3) float64 array of vertex positions, in file order.
    F : (m, 3) int64 array of 0-based triangle indices. Polygons are
        fan-triangulated (logged as a warning).

    Raises
    ------
    MeshError
        With a one-line message naming the file (and line) and the problem.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in MESH_EXTENSIONS:
        raise MeshError(
            f"{path}: unknown mesh extension '{ext or '(none)'}'; "
            f"expected one of {', '.join(MESH_EXTENSIONS)}"
        )
    if not os.path.exists(path):
        raise MeshError(f"{path}: no such file")
    if os.path.isdir(path):
        raise MeshError(f"{path}: is a directory, not a mesh file")
    try:
        if ext in (".off", ".obj"):
            with open(path, "rb") as fh:
                raw = fh.read()
        else:
            with open(path, "rb"):
                pass
    except OSError as exc:
        raise MeshError(f"{path}: cannot read file ({exc.strerror})") from None
    if ext == ".ply" and _ply_has_no_faces(path):
        raise MeshError(f"{path}: no faces (a point cloud); this needs a triangle mesh")
    if ext == ".off":
        V, faces = _parse_off(raw, path)
    elif ext == ".obj":
        V, faces = _parse_obj(raw, path)
    else:
        V, faces = _load_trimesh(path, ext)
    F = _triangulate(faces, path)
    if validate:
        validate_mesh(V, F, name=path)
    return V, F


def read_surface(path):
    """Read a mesh or a point cloud: ``(V, F, N)``.

    A mesh (OFF, OBJ, PLY with faces, STL): as :func:`read_mesh`, N None. A point
    cloud (a PLY without faces, or XYZ): F None, N the (n, 3) normals where the file
    has them (PLY ``nx ny nz``, XYZ columns 4-6), else None. Validated either way.
    """
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in MESH_EXTENSIONS + CLOUD_EXTENSIONS:
        raise MeshError(
            f"{path}: unknown extension '{ext or '(none)'}'; expected a mesh "
            f"({', '.join(MESH_EXTENSIONS)}) or a point cloud "
            f"({', '.join(CLOUD_EXTENSIONS)})"
        )
    if is_point_cloud(path):
        V, N = read_point_cloud(path)
        return V, None, N
    V, F = read_mesh(path)
    return V, F, None


def is_point_cloud(path):
    """True for an XYZ file or a PLY file whose header declares no faces."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    return ext == ".xyz" or (ext == ".ply" and os.path.isfile(path) and _ply_has_no_faces(path))


def _ply_has_no_faces(path):
    """True when the PLY header declares no face element (or zero faces)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return False  # let the mesh reader report it
    for line in head[:end].decode("latin-1").splitlines():
        tok = line.split()
        if len(tok) >= 3 and tok[0] == "element" and tok[1] == "face":
            return tok[2] == "0"
    return True


def read_point_cloud(path, validate=True):
    """Read a point cloud from a PLY without faces or an XYZ text file.

    Returns ``V`` (n, 3) float64 in file order and ``N`` (n, 3) float64 normals
    (PLY properties ``nx ny nz``; XYZ lines of 6 numbers) or None. Raises
    ``MeshError`` with the file (and line) and the problem; validated by
    :func:`sfop.cloud.validate_cloud` unless ``validate`` is False.
    """
    from .cloud import validate_cloud

    path = os.fspath(path)
    ext = os.path.splitext(path)[1].lower()
    if ext not in CLOUD_EXTENSIONS:
        raise MeshError(
            f"{path}: unknown point-cloud extension '{ext or '(none)'}'; "
            f"expected one of {', '.join(CLOUD_EXTENSIONS)}"
        )
    if not os.path.exists(path):
        raise MeshError(f"{path}: no such file")
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise MeshError(f"{path}: cannot read file ({exc.strerror})") from None
    if ext == ".xyz":
        V, N = _parse_xyz(raw, path)
    else:
        V, N = _ply_points(path)
    if validate:
        validate_cloud(V, N, name=path)
    return V, N


def _parse_xyz(raw, path):
    rows, width = [], None
    for no, tokens in _content_lines(_decode(raw, path)):
        if len(tokens) not in (3, 6) or (width is not None and len(tokens) != width):
            want = {
                None: "3 or 6 numbers (x y z [nx ny nz])",
                3: "3 numbers (x y z) like the first line",
                6: "6 numbers (x y z nx ny nz) like the first line",
            }[width]
            raise MeshError(f"{path}, line {no}: expected {want}, got {len(tokens)}")
        width = len(tokens)
        try:
            rows.append([float(t) for t in tokens])
        except ValueError:
            raise MeshError(f"{path}, line {no}: expected numbers, got '{' '.join(tokens)[:40]}'") from None
    if not rows:
        raise MeshError(f"{path}: empty file")
    P = np.asarray(rows, dtype=np.float64)
    return P[:, :3], (P[:, 3:] if width == 6 else None)


def _ply_points(path):
    try:
        import trimesh

        cloud = trimesh.load(path, process=False)
    except Exception as exc:  # trimesh raises many types for malformed files
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise MeshError(f"{path}: cannot parse .ply file ({msg[:120]})") from None
    V = np.asarray(getattr(cloud, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    if not len(V):
        raise MeshError(f"{path}: no points")
    raw = cloud.metadata.get("_ply_raw", {}).get("vertex", {}).get("data")
    N = None
    names = raw.keys() if isinstance(raw, dict) else getattr(getattr(raw, "dtype", None), "names", None) or ()
    if all(c in names for c in ("nx", "ny", "nz")):  # binary PLY: a record array; ASCII: a dict
        N = np.column_stack([np.ravel(raw[c]) for c in ("nx", "ny", "nz")]).astype(np.float64)
    return V, N


def _decode(raw, path):
    if b"\x00" in raw[:4096]:
        raise MeshError(f"{path}: binary data in a text mesh format")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError:
        return raw.decode("latin-1")


def _content_lines(text):
    """Yield (line_number, tokens) for non-empty lines, comments removed."""
    for no, line in enumerate(text.splitlines(), start=1):
        cut = line.find("#")
        if cut >= 0:
            line = line[:cut]
        tokens = line.split()
        if tokens:
            yield no, tokens


def _off_blocks(text):
    """``(V, F)`` of a plain OFF text read block by block by numpy's C reader, or None.

    Plain: the header and the counts each on their own line, then exactly the
    vertex lines (3 coordinates, extra columns ignored) and the triangle lines,
    with no comment or blank line among them. Anything else is None, and the
    line-by-line reader (:func:`_parse_off`) reads the file, naming the line of
    any error; the two agree on every plain file.
    """
    lines = text.splitlines()
    if len(lines) < 2:
        return None
    head, counts = lines[0].split(), lines[1].split()
    if len(head) != 1 or not head[0].upper().endswith("OFF") or len(counts) < 2:
        return None
    try:
        nv, nf = int(counts[0]), int(counts[1])
        if not (0 < nv and 0 < nf and 2 + nv + nf <= len(lines)):
            return None
        V = np.loadtxt(lines[2 : 2 + nv], dtype=np.float64, comments=None, ndmin=2)
        F = np.loadtxt(lines[2 + nv : 2 + nv + nf], dtype=np.int64, comments=None, ndmin=2)
    except (ValueError, OverflowError):
        return None
    if V.shape[0] != nv or V.shape[1] < 3 or F.shape[0] != nf or F.shape[1] < 4 or (F[:, 0] != 3).any():
        return None
    return np.ascontiguousarray(V[:, :3]), np.ascontiguousarray(F[:, 1:4])


def _parse_off(raw, path):
    text = _decode(raw, path)
    fast = _off_blocks(text)
    if fast is not None:
        return fast
    lines = _content_lines(text)
    try:
        no, tokens = next(lines)
    except StopIteration:
        raise MeshError(f"{path}: empty file") from None
    head = tokens[0]
    if not head.upper().endswith("OFF"):
        raise MeshError(f"{path}, line {no}: expected an OFF header, got '{head[:20]}'")
    if "BINARY" in [t.upper() for t in tokens[1:]]:
        raise MeshError(f"{path}, line {no}: binary OFF is not supported; convert to ASCII or PLY")
    # COFF, NOFF, STOFF...: extra per-vertex columns (colours, normals) are ignored.
    counts = tokens[1:]
    if not counts:
        try:
            no, counts = next(lines)
        except StopIteration:
            raise MeshError(f"{path}: missing vertex/face counts after the header") from None
    try:
        nv, nf = int(counts[0]), int(counts[1])
    except (ValueError, IndexError):
        raise MeshError(
            f"{path}, line {no}: expected 'vertices faces edges' counts, got '{' '.join(counts)[:40]}'"
        ) from None
    if nv < 0 or nf < 0:
        raise MeshError(f"{path}, line {no}: negative vertex or face count")
    V = []  # not preallocated from the header: the counts may be absurd
    for i in range(nv):
        try:
            no, tokens = next(lines)
        except StopIteration:
            raise MeshError(f"{path}: file ends after {i} of {nv} vertices") from None
        try:
            V.append([float(tokens[0]), float(tokens[1]), float(tokens[2])])
        except (ValueError, IndexError):
            raise MeshError(
                f"{path}, line {no}: expected 3 vertex coordinates, got '{' '.join(tokens)[:40]}'"
            ) from None
    faces = []
    for j in range(nf):
        try:
            no, tokens = next(lines)
        except StopIteration:
            raise MeshError(f"{path}: file ends after {j} of {nf} faces") from None
        try:
            n = int(tokens[0])
            face = [int(t) for t in tokens[1 : 1 + n]]
        except ValueError:
            raise MeshError(
                f"{path}, line {no}: expected a face 'n i1 ... in', got '{' '.join(tokens)[:40]}'"
            ) from None
        if len(face) != n:
            raise MeshError(f"{path}, line {no}: face announces {n} vertices but lists {len(face)}")
        faces.append((no, face))
    return np.asarray(V, dtype=np.float64).reshape(-1, 3), faces


def _parse_obj(raw, path):
    text = _decode(raw, path)
    verts, faces = [], []
    for no, tokens in _content_lines(text):
        key = tokens[0]
        if key == "v":
            try:
                verts.append([float(tokens[1]), float(tokens[2]), float(tokens[3])])
            except (ValueError, IndexError):
                raise MeshError(
                    f"{path}, line {no}: expected 'v x y z', got '{' '.join(tokens)[:40]}'"
                ) from None
        elif key == "f":
            face = []
            for tok in tokens[1:]:
                try:
                    idx = int(tok.split("/")[0])
                except ValueError:
                    raise MeshError(f"{path}, line {no}: bad face index '{tok}'") from None
                if idx < 0:
                    idx = len(verts) + idx + 1
                face.append(idx - 1)
            faces.append((no, face))
    return np.asarray(verts, dtype=np.float64).reshape(-1, 3), faces


def _load_trimesh(path, ext):
    try:
        import trimesh
    except ImportError:  # pragma: no cover - trimesh is a hard dependency
        raise MeshError(f"{path}: reading {ext} files needs trimesh") from None
    try:
        mesh = trimesh.load(path, process=False, force="mesh")
    except Exception as exc:  # trimesh raises many types for malformed files
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise MeshError(f"{path}: cannot parse {ext} file ({msg[:120]})") from None
    V = np.asarray(getattr(mesh, "vertices", np.zeros((0, 3))), dtype=np.float64).reshape(-1, 3)
    F = np.asarray(getattr(mesh, "faces", np.zeros((0, 3))), dtype=np.int64).reshape(-1, 3)
    if ext == ".stl" and len(V):
        # STL stores a triangle soup without vertex indices: number the distinct
        # positions in order of first appearance.
        keep, index = first_copies(V)
        V = V[keep]
        F = index[F]
    return V, F


def _triangulate(faces, path):
    """Turn the parsed face list into an (m, 3) array, fan-triangulating polygons."""
    if isinstance(faces, np.ndarray):
        return faces.astype(np.int64).reshape(-1, 3)
    tris = []
    n_poly = 0
    for no, face in faces:
        if len(face) < 3:
            where = f", line {no}" if no else ""
            raise MeshError(f"{path}{where}: face with {len(face)} vertices (need at least 3)")
        big = [i for i in face if not -(2**62) < i < 2**62]
        if big:
            where = f", line {no}" if no else ""
            raise MeshError(f"{path}{where}: vertex index {str(big[0])[:24]} out of range")
        if len(face) > 3:
            n_poly += 1
            for t in range(1, len(face) - 1):
                tris.append((face[0], face[t], face[t + 1]))
        else:
            tris.append(tuple(face))
    if n_poly:
        log.warning("%s: %d polygon faces with more than 3 vertices were fan-triangulated", path, n_poly)
    return np.asarray(tris, dtype=np.int64).reshape(-1, 3)


def validate_mesh(V, F, name="mesh"):
    """Check that (V, F) is a triangle mesh fit for matching.

    Refuses (``MeshError``) what cannot be repaired: no vertices or faces,
    non-finite coordinates, face indices out of range, zero total area. Defects
    that can be repaired without moving or renumbering the input vertices
    (duplicated vertices or faces, faces that repeat a vertex, unreferenced
    vertices) pass: :func:`sfop.repair.repair_mesh` handles them. Several
    connected components are allowed (logged by the repair step).

    Parameters
    ----------
    V : (n, 3) array_like of float
    F : (m, 3) array_like of int
    name : str, used in messages (the file name).
    """
    V = np.asarray(V)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3:
        raise MeshError(f"{name}: vertices must be an (n, 3) array, got shape {V.shape}")
    if F.ndim != 2 or F.shape[1] != 3:
        raise MeshError(f"{name}: faces must be an (m, 3) array of triangles, got shape {F.shape}")
    if len(V) == 0 or len(F) == 0:
        if len(V) and not len(F):
            raise MeshError(
                f"{name}: no faces, {len(V)} points only (a point cloud); this needs a triangle mesh"
            )
        raise MeshError(f"{name}: empty mesh ({len(V)} vertices, {len(F)} faces)")
    bad = ~np.isfinite(V).all(axis=1)
    if bad.any():
        raise MeshError(
            f"{name}: non-finite coordinates at {bad.sum()} vertices (first: vertex {np.flatnonzero(bad)[0]})"
        )
    out = (F < 0) | (F >= len(V))
    if out.any():
        j = int(np.flatnonzero(out.any(axis=1))[0])
        raise MeshError(
            f"{name}: face {j} has vertex index {int(F[j][out[j]][0])} out of range [0, {len(V) - 1}]"
        )
    if not face_areas(prescale(V)[0], F).sum() > 1e-300:
        raise MeshError(f"{name}: total surface area is zero")


def check_writable(path):
    """Fail early (``InputError``) if ``path`` cannot be created or replaced."""
    path = os.fspath(path)
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise InputError(f"{path}: output path is a directory")
    if not os.path.isdir(folder):
        raise InputError(f"{path}: cannot write output, directory '{folder}' does not exist")
    if not os.access(folder, os.W_OK):
        raise InputError(f"{path}: cannot write output, directory '{folder}' is not writable")


def write_atomic(path, write, binary=False):
    """Call ``write(fh)`` on a temporary file next to ``path`` (text, or binary), then rename it."""
    path = os.fspath(path)
    check_writable(path)
    folder = os.path.dirname(os.path.abspath(path))
    fd, tmp = tempfile.mkstemp(prefix="." + os.path.basename(path) + ".", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, "wb" if binary else "w") as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise InputError(f"{path}: cannot write output ({exc.strerror})") from None
        raise


def write_map(path, p2p, one_based=False):
    """Write a point map: line i holds the target vertex matched to source vertex i."""
    p2p = np.asarray(p2p, dtype=np.int64) + (1 if one_based else 0)
    write_atomic(path, lambda fh: np.savetxt(fh, p2p, fmt="%d"))


def read_index_table(path, what="index file", max_columns=2):
    """Integer table from a text file: one row per non-empty line, ``#`` comments.

    Returns ``(table, lines)``: the (r, c) int64 table (c <= ``max_columns``, the
    same on every row) and the (r,) file line number of each row. Errors name the
    file and the line (``InputError``).
    """
    path = os.fspath(path)
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as exc:
        raise InputError(f"{path}: cannot read {what} ({exc.strerror})") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise InputError(f"{path}: {what} is not a text file") from None
    rows, where, ncol = [], [], None
    for no, line in enumerate(text.splitlines(), start=1):
        tokens = line.split("#", 1)[0].split()
        if not tokens:
            continue
        if ncol is None:
            ncol = len(tokens)
        if len(tokens) != ncol or ncol > max_columns:
            raise InputError(
                f"{path}, line {no}: expected {min(ncol, max_columns)} integer column(s), got {len(tokens)}"
            )
        if not all(
            t.lstrip("-").isascii() and t.lstrip("-").isdigit() and t.count("-") <= 1 and not t.endswith("-")
            for t in tokens
        ):
            raise InputError(
                f"{path}, line {no}: expected integer vertex indices, got '{' '.join(tokens)[:30]}'"
            )
        if any(len(t) > 18 for t in tokens):
            raise InputError(f"{path}, line {no}: vertex index out of range '{' '.join(tokens)[:30]}'")
        rows.append([int(t) for t in tokens])
        where.append(no)
    if not rows:
        raise InputError(f"{path}: empty {what}")
    return np.array(rows, dtype=np.int64), np.array(where)


def read_ground_truth(path, base="auto"):
    """Ground-truth vertex indices from a text file, 0-based: an (r, c) int64 table, c = 1 or 2.

    One column: a list of vertices (a FAUST/TOSCA ``.vts`` file: row j of two
    such files are corresponding points), or a map (line i: the target vertex of
    source vertex i). Two columns: (source vertex, target vertex) pairs.
    base : "auto" (1 for ``.vts`` files, else 0), 0 or 1. A 1-based file that
    holds a 0 is refused. Errors name the file and line (``InputError``).
    """
    path = os.fspath(path)
    if base == "auto":
        base = 1 if path.lower().endswith(".vts") else 0
    if int(base) not in (0, 1):
        raise InputError(f"ground-truth index base must be 'auto', 0 or 1, got {base!r}")
    if not os.path.exists(path):
        raise InputError(f"{path}: no ground-truth file")
    table, lines = read_index_table(path, "ground truth")
    if int(base) == 1 and table.min() < 1:
        row = int(np.flatnonzero((table < 1).any(axis=1))[0])
        raise InputError(f"{path}, line {lines[row]}: expected 1-based vertex indices, found {table.min()}")
    return table - int(base)


def ground_truth_pairs(table):
    """``(idx_a, idx_b)`` of a :func:`read_ground_truth` table: two columns are pairs;
    one column is a map, line i holding the target vertex of source vertex i."""
    table = np.asarray(table)
    if table.shape[1] == 1:
        return np.arange(len(table)), table[:, 0]
    return table[:, 0], table[:, 1]


def read_map(path, n_source=None, n_target=None, one_based=False):
    """Read a point map written by :func:`write_map` (one index per line); checks
    its length against ``n_source`` and its range against ``n_target``."""
    path = os.fspath(path)
    table, lines = read_index_table(path, "map", max_columns=1)
    p2p = table[:, 0]
    if one_based:
        p2p = p2p - 1
    if n_source is not None and len(p2p) != n_source:
        raise InputError(f"{path}: map has {len(p2p)} lines but the source mesh has {n_source} vertices")
    if n_target is not None and (p2p.min() < 0 or p2p.max() >= n_target):
        i = int(np.flatnonzero((p2p < 0) | (p2p >= n_target))[0])
        raise InputError(
            f"{path}, line {lines[i]}: index out of range for a target with {n_target} vertices"
            + (" (is the map 1-based?)" if not one_based and p2p.max() == n_target else "")
        )
    return p2p


def write_off(path, V, F):
    """Write a triangle mesh as ASCII OFF, atomically, vertices in the given order
    (coordinates with 17 significant digits: read back exactly)."""
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)

    def write(fh):
        fh.write(f"OFF\n{len(V)} {len(F)} 0\n")
        np.savetxt(fh, V, fmt="%.17g")
        np.savetxt(fh, np.c_[np.full(len(F), F.shape[1] if F.ndim == 2 else 3), F], fmt="%d")

    write_atomic(path, write)
    return os.fspath(path)


def write_matrix(path, C):
    """Write a dense matrix as whitespace-separated text, atomically."""
    write_atomic(path, lambda fh: np.savetxt(fh, np.asarray(C), fmt="%.10g"))
