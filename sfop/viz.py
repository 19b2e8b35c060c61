"""Pictures of correspondences, rendered off-screen (matplotlib, Agg; optional extra).

Colours: the target is coloured by a smooth function of position (its
normalised coordinates as RGB) and the source through the map, so a correct map
shows the same colour pattern on both, and a flip shows mirrored colours.
"""
import numpy as np

from .errors import InputError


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
    from .io import write_atomic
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
    order = np.argsort(errors)        # a vertex listed twice keeps its largest error
    out[np.asarray(points)[order]] = cmap(np.clip(np.asarray(errors)[order] / vmax, 0, 1))[:, :3]
    return out


def _axes_mesh(ax, V, F, colors, elev, azim):
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection
    tri = V[F]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    e, a = np.radians(elev), np.radians(azim)
    view = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    shade = 0.35 + 0.65 * np.abs(n @ view)
    fc = colors[F].mean(axis=1) * shade[:, None]
    ax.add_collection3d(Poly3DCollection(tri, facecolors=np.clip(fc, 0, 1), edgecolors="none"))
    lo, hi = V.min(axis=0), V.max(axis=0)
    c, r = (lo + hi) / 2, (hi - lo).max() / 2
    ax.set_xlim(c[0] - r, c[0] + r)
    ax.set_ylim(c[1] - r, c[1] + r)
    ax.set_zlim(c[2] - r, c[2] + r)
    ax.view_init(elev=elev, azim=azim)
    ax.set_axis_off()


def render_panels(panels, path, elev=10.0, azim=0.0, size=4.0, dpi=100):
    """Write a PNG with one 3D panel per (title, V, F, colors), side by side, same viewpoint."""
    plt = _pyplot()
    fig = plt.figure(figsize=(size * len(panels), size), dpi=dpi)
    # stand the shapes up: the longest extent of the first one becomes the vertical axis
    # (a cyclic permutation of the coordinates, i.e. a rotation: no mirroring)
    ext = np.ptp(np.asarray(panels[0][1], float), axis=0)
    shift = 2 - int(np.argmax(ext))
    for i, (title, V, F, colors) in enumerate(panels):
        ax = fig.add_subplot(1, len(panels), i + 1, projection="3d")
        V = np.roll(np.asarray(V, float), shift, axis=1)
        _axes_mesh(ax, V, np.asarray(F), np.asarray(colors, float), elev, azim)
        ax.set_title(title)
    fig.subplots_adjust(left=0, right=1, bottom=0, top=0.92, wspace=0)
    _save(fig, path)


def write_colored_ply(path, V, F, colors):
    """ASCII PLY with one RGB colour (0-255) per vertex, written atomically."""
    from .io import write_atomic
    rgb = np.clip(np.round(np.asarray(colors) * 255), 0, 255).astype(np.int64)

    def write(fh):
        fh.write("ply\nformat ascii 1.0\n")
        fh.write(f"element vertex {len(V)}\nproperty float x\nproperty float y\nproperty float z\n")
        fh.write("property uchar red\nproperty uchar green\nproperty uchar blue\n")
        fh.write(f"element face {len(F)}\nproperty list uchar int vertex_indices\nend_header\n")
        np.savetxt(fh, np.c_[V, rgb], fmt=["%.7g"] * 3 + ["%d"] * 3)
        np.savetxt(fh, np.c_[np.full(len(F), 3), F], fmt="%d")
    write_atomic(path, write)


def plot_bank(schedule, path, lam_max=1.0, samples=400):
    """PNG of each stage's filters h_s(lambda) over [0, 1.2 lam_max] and its mask
    M_ij = sum_s (h_s(l_i) - h_s(l_j))^2 on that grid; returns the plotted values."""
    plt = _pyplot()
    lam = np.linspace(0.0, 1.2 * lam_max, samples)
    stages = schedule.stages
    fig, axes = plt.subplots(2, len(stages), figsize=(4 * len(stages), 7), squeeze=False)
    values = []
    for i, st in enumerate(stages):
        H = st.bank(lam, lam_max)
        values.append(H)
        ax = axes[0, i]
        for s, h in enumerate(H):
            ax.plot(lam / lam_max, h, label=f"h{s + 1}")
        ax.plot(lam / lam_max, (H ** 2).sum(axis=0), "k--", lw=1, label="G = sum h^2")
        ax.set_xlabel("lambda / lambda_max")
        ax.set_title(f"stages[{i}]: {st.family}")
        if len(H) <= 10:
            ax.legend(fontsize=7)
        M = ((H[:, :, None] - H[:, None, :]) ** 2).sum(axis=0)
        im = axes[1, i].imshow(M, origin="lower", extent=[0, 1.2, 0, 1.2], cmap="viridis")
        axes[1, i].set_title("mask sum_s (h_s(l_i) - h_s(l_j))^2")
        fig.colorbar(im, ax=axes[1, i], fraction=0.046)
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
