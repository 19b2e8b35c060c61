"""Pictures of correspondences, rendered off-screen (matplotlib, Agg; optional extra).

Colours: the target is coloured by a smooth function of position (its
normalised coordinates as RGB) and the source through the map, so a correct map
shows the same colour pattern on both, and a flip shows mirrored colours.
"""

import os

import numpy as np

from .errors import InputError
from .geometry import face_cross
from .io import write_atomic


def _pyplot():
    """matplotlib.pyplot on the Agg (off-screen) back end, or a clear InputError."""
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise InputError("pictures need matplotlib: pip install 'sfop[viz]'") from None
    return plt


def _save(fig, path):

    write_atomic(path, lambda fh: fig.savefig(fh, format="png"), binary=True)
    _pyplot().close(fig)


def position_colors(V):
    """(n, 3) RGB in [0, 1]: each coordinate rescaled to [0.1, 0.9] over the mesh."""
    V = np.asarray(V, dtype=np.float64)
    lo, hi = V.min(axis=0), V.max(axis=0)
    return 0.1 + 0.8 * (V - lo) / np.where(hi > lo, hi - lo, 1.0)


def transfer_colors(p2p, colors_b):
    """Colours of the source: each vertex of a takes the colour of its vertex of b."""
    return np.asarray(colors_b)[np.asarray(p2p)]


def error_colors(n, points, errors, vmax=0.1):
    """(n, 3) heat-map colours: vertices at ``points`` coloured by ``errors``/vmax, others grey."""
    import matplotlib

    cmap = matplotlib.colormaps["inferno"]
    out = np.full((n, 3), 0.75)
    order = np.argsort(errors)  # a vertex listed twice keeps its largest error
    out[np.asarray(points)[order]] = cmap(np.clip(np.asarray(errors)[order] / vmax, 0, 1))[:, :3]
    return out


def camera(elev, azim):
    """(3, 3) rows: the screen's right and up directions and the direction towards the
    camera, for a camera at elevation ``elev`` and azimuth ``azim`` (degrees; matplotlib's
    convention), orthographic."""
    e, a = np.radians(elev), np.radians(azim)
    right = np.array([-np.sin(a), np.cos(a), 0.0])
    up = np.array([-np.sin(e) * np.cos(a), -np.sin(e) * np.sin(a), np.cos(e)])
    view = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    return np.vstack([right, up, view])


def _draw_mesh(ax, V, F, colors, R):
    """Painter's-algorithm drawing of (V, F) seen through camera ``R`` on 2D axes ``ax``."""
    from matplotlib.collections import PolyCollection

    P = V @ R.T  # (n, 3): screen x, screen y, depth towards the camera
    n = face_cross(V, F)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    shade = 0.35 + 0.65 * np.abs(n @ R[2])
    fc = np.clip(colors[F].mean(axis=1) * shade[:, None], 0, 1)
    order = np.argsort(P[F, 2].mean(axis=1))  # far faces first
    tri = P[F[order], :2]
    ax.add_collection(PolyCollection(tri, facecolors=fc[order], edgecolors=fc[order], linewidths=0.3))


def render_panels(panels, path, elev=10.0, azim=0.0, size=4.0, dpi=100):
    """Write a PNG with one panel per (title, V, F, colors), side by side.

    One camera and one scale for every panel (orthographic, ``elev``/``azim`` as
    in matplotlib); each panel is cropped to its shape, so the shapes fill the
    picture. ``size``: the picture's height in inches; widths follow the shapes.
    """
    plt = _pyplot()
    # stand the shapes up: the longest extent of the first one becomes the vertical axis
    # (a cyclic permutation of the coordinates, i.e. a rotation: no mirroring)
    ext = np.ptp(np.asarray(panels[0][1], float), axis=0)
    shift = 2 - int(np.argmax(ext))
    R = camera(elev, azim)
    views = []
    for title, V, F, colors in panels:
        V = np.roll(np.asarray(V, float), shift, axis=1)
        xy = V @ R[:2].T
        views.append((title, V, np.asarray(F), np.asarray(colors, float), xy.min(axis=0), xy.max(axis=0)))
    height = max(hi[1] - lo[1] for *_, lo, hi in views)
    pad, title_h = 0.03 * height, 0.08 * height  # margins, in shape units
    widths = [max(hi[0] - lo[0], 0.35 * height) + 2 * pad for *_, lo, hi in views]
    total_h = height + 2 * pad + title_h
    fig = plt.figure(figsize=(size * sum(widths) / total_h, size), dpi=dpi)
    left = 0.0
    for (title, V, F, colors, lo, hi), w in zip(views, widths, strict=True):
        ax = fig.add_axes((left / sum(widths), 0.0, w / sum(widths), 1.0))
        cx = 0.5 * (lo[0] + hi[0])
        ax.set_xlim(cx - w / 2, cx + w / 2)
        ax.set_ylim(lo[1] - pad, lo[1] - pad + total_h)
        ax.set_aspect("equal")
        _draw_mesh(ax, V, F, colors, R)
        ax.text(cx, lo[1] + height + pad + 0.5 * title_h, title, ha="center", va="center", fontsize=10)
        ax.set_axis_off()
        left += w
    _save(fig, path)


def write_colored_ply(path, V, F, colors):
    """ASCII PLY with one RGB colour (0-255) per vertex, written atomically; F None
    for a point cloud (no face element)."""

    rgb = np.clip(np.round(np.asarray(colors) * 255), 0, 255).astype(np.int64)

    def write(fh):
        fh.write("ply\nformat ascii 1.0\n")
        fh.write(f"element vertex {len(V)}\nproperty float x\nproperty float y\nproperty float z\n")
        fh.write("property uchar red\nproperty uchar green\nproperty uchar blue\n")
        if F is not None:
            fh.write(f"element face {len(F)}\nproperty list uchar int vertex_indices\n")
        fh.write("end_header\n")
        np.savetxt(fh, np.c_[V, rgb], fmt=["%.7g"] * 3 + ["%d"] * 3)
        if F is not None:
            np.savetxt(fh, np.c_[np.full(len(F), 3), F], fmt="%d")

    write_atomic(path, write)


def colored_paths(folder, source, target):
    """The two PLY files of :func:`write_colored_pair` in ``folder``: ``STEM.ply`` of
    each input (``STEM_source.ply`` and ``STEM_target.ply`` when the stems are equal)."""

    def stem(p):
        return os.path.splitext(os.path.basename(os.fspath(p)))[0]

    na, nb = stem(source), stem(target)
    if na == nb:
        na, nb = na + "_source", nb + "_target"
    return os.path.join(folder, na + ".ply"), os.path.join(folder, nb + ".ply")


def write_colored_pair(paths, Va, Fa, Vb, Fb, p2p):
    """The target coloured by position and the source through the map ``p2p`` (n_a,),
    as two PLY files ``paths`` (meshes or point clouds: F None), for MeshLab or Blender."""
    cb = position_colors(Vb)
    write_colored_ply(paths[0], Va, Fa, transfer_colors(p2p, cb))
    write_colored_ply(paths[1], Vb, Fb, cb)


def penalty_mask(H):
    """The paper's filter-analysis mask, (k, k): sum_s (h_s(l_i) - h_s(l_j))^2 for
    filter values H (S, k) on one eigenvalue grid (zero on the diagonal)."""
    return ((H[:, :, None] - H[:, None, :]) ** 2).sum(axis=0)


def refinement_mask(H):
    """The mask the refinement applies to C_pi, (k, k): sum_s h_s(l_i) h_s(l_j) / G(l_j),
    G = sum_s h_s^2, for one bank H (S, k) on one grid (NaN where G vanishes)."""
    G = (H**2).sum(axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(G[None, :] > 0, (H.T @ H) / G[None, :], np.nan)


def plot_bank(schedule, path, lam_max=1.0, samples=400, against=None):
    """PNG of each stage's filters h_s(lambda) over [0, 1.2 lam_max], its
    :func:`penalty_mask` and its :func:`refinement_mask` on that grid, with ``against``
    (another schedule) the columns of its stages after them; returns ``(lam, values)``,
    the grid and each stage's (S, samples) filter values, in the columns' order."""
    plt = _pyplot()
    lam = np.linspace(0.0, 1.2 * lam_max, samples)
    shown = [schedule] + ([] if against is None else [against])
    stages = [
        (sch.name if against is not None else "", i, st) for sch in shown for i, st in enumerate(sch.stages)
    ]
    fig, axes = plt.subplots(3, len(stages), figsize=(4 * len(stages), 10.5), squeeze=False)
    values = []
    for col, (name, i, st) in enumerate(stages):
        H = st.bank(lam, lam_max)
        values.append(H)
        ax = axes[0, col]
        for s, h in enumerate(H):
            ax.plot(lam / lam_max, h, label=f"h{s + 1}")
        ax.plot(lam / lam_max, (H**2).sum(axis=0), "k--", lw=1, label="G = sum h^2")
        ax.set_xlabel("lambda / lambda_max")
        ax.set_title(f"{name + ': ' if name else ''}stages[{i}]: {st.family}")
        if len(H) <= 10:
            ax.legend(fontsize=7)
        for row, M, title in (
            (1, penalty_mask(H), "penalty sum_s (h_s(l_i) - h_s(l_j))^2"),
            (2, refinement_mask(H), "refinement mask sum_s h_s(l_i) h_s(l_j) / G(l_j)"),
        ):
            ax = axes[row, col]
            im = ax.imshow(M, origin="lower", extent=[0, 1.2, 0, 1.2], cmap="viridis")
            ax.set_title(title, fontsize=8)
            ax.set_xlabel("lambda_j / lambda_max (target)")
            ax.set_ylabel("lambda_i / lambda_max (source)")
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.tight_layout()
    _save(fig, path)
    return lam, values


def plot_curves(curves, path):
    """PNG of cumulative error curves: ``curves`` is a list of (label, thresholds, share)."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(5, 4))
    for label, th, share in curves:
        ax.plot(np.asarray(th) * 100, np.asarray(share) * 100, label=label)
    ax.set_xlabel("geodesic error x100")
    ax.set_ylabel("% of points")
    ax.set_ylim(0, 100)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    _save(fig, path)
