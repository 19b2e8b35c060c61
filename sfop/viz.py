"""Pictures of correspondences, rendered off-screen (matplotlib, Agg; optional extra).

Colours: the target is coloured by a smooth function of position (its
normalised coordinates as RGB) and the source through the map, so a correct map
shows the same colour pattern on both, and a flip shows mirrored colours.
"""
import numpy as np

from .errors import InputError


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
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise InputError("pictures need matplotlib: pip install 'sfop[viz]'") from None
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
    from .io import write_atomic
    write_atomic(path, lambda fh: fig.savefig(fh, format="png"), binary=True)
    plt.close(fig)
