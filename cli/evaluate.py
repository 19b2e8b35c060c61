"""``sfop eval`` and ``sfop show``: a map against ground truth, and its picture."""

import json
import os

import click

import sfop
from sfop import io, viz
from sfop.evaluate import Geodesics, geodesic_error, read_pair_ground_truth
from sfop.geometry import unit_area

from .common import check_output, force_option, user_errors, verbosity


@click.command("eval")
@click.argument("source", type=click.Path(dir_okay=False))
@click.argument("target", type=click.Path(dir_okay=False))
@click.argument("map_files", metavar="MAP...", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "--gt-a", type=click.Path(dir_okay=False), help="Ground-truth points on SOURCE (e.g. FAUST_r .vts)."
)
@click.option("--gt-b", type=click.Path(dir_okay=False), help="Corresponding points on TARGET, row by row.")
@click.option(
    "--gt",
    "gt_pairs",
    type=click.Path(dir_okay=False),
    help="Ground truth in one file: two columns (source vertex, target vertex), or one "
    "column whose line i is the target vertex of source vertex i.",
)
@click.option(
    "--gt-b-sym",
    type=click.Path(dir_okay=False),
    help="Mirrored ground truth on TARGET (e.g. *.sym.vts), to detect symmetric flips.",
)
@click.option(
    "--gt-base",
    type=click.Choice(["auto", "0", "1"]),
    default="auto",
    show_default=True,
    help="Index base of ground-truth files; auto: 1 for .vts, else 0.",
)
@click.option("--one-based", is_flag=True, help="MAP holds 1-based indices.")
@click.option(
    "--normalize",
    type=click.Choice(["area", "diameter"]),
    default="area",
    show_default=True,
    help="Divide geodesic distances by sqrt(area of TARGET) or by its geodesic diameter.",
)
@click.option(
    "--json", "as_json", is_flag=True, help="Print per-point statistics and the cumulative curve as JSON."
)
@click.option(
    "--plot",
    "plot_out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Write the cumulative error curve(s) as a PNG (needs matplotlib).",
)
@force_option
@user_errors
@verbosity
def eval_cmd(
    source,
    target,
    map_files,
    gt_a,
    gt_b,
    gt_pairs,
    gt_b_sym,
    gt_base,
    one_based,
    normalize,
    as_json,
    plot_out,
    force,
    verbose,
    quiet,
):
    """Mean geodesic error of each MAP (SOURCE -> TARGET) against ground truth.

    Geodesics are heat-method distances on the intrinsic Delaunay triangulation of
    TARGET (potpourri3d), from the ground-truth points only. Errors are printed x100
    (the published tables' unit).

    \b
    Examples:
      sfop eval examples/a.off examples/b.off map.txt --gt examples/gt.txt
      sfop eval a.off b.off zoomout.txt meyer.txt --gt gt.txt --plot curves.png
      sfop eval tr_reg_080.off tr_reg_081.off map.txt --gt-a tr_reg_080.vts \\
          --gt-b tr_reg_081.vts --gt-b-sym tr_reg_081.sym.vts --json
    """
    if gt_pairs and (gt_a or gt_b):
        raise click.UsageError("give either --gt or --gt-a/--gt-b, not both")
    if not gt_pairs and not (gt_a and gt_b):
        raise click.UsageError("ground truth needed: --gt PAIRS or both --gt-a and --gt-b")
    Va = io.read_surface(source)[0]  # the source may be a point cloud
    Vb, Fb = sfop.read_mesh(target)  # geodesics need the target's triangles
    maps = [sfop.read_map(f, len(Va), len(Vb), one_based=one_based) for f in map_files]
    if plot_out:
        check_output(plot_out, force)
    gt = read_pair_ground_truth(len(Va), len(Vb), gt_pairs, gt_a, gt_b, gt_b_sym, gt_base)
    geo = Geodesics(Vb, Fb)
    evs = [
        geodesic_error(p2p, Vb, Fb, gt.on_a, gt.on_b, gt.on_b_sym, normalize=normalize, geo=geo)
        for p2p in maps
    ]
    if plot_out:
        curves = []
        for f, ev in zip(map_files, evs, strict=True):
            c = ev.summary()["curve"]
            curves.append((os.path.basename(f), c["thresholds"], c["share"]))
        viz.plot_curves(curves, plot_out)
    if as_json:
        out = [dict(ev.summary(), map=f) for f, ev in zip(map_files, evs, strict=True)]
        click.echo(json.dumps(out[0] if len(out) == 1 else out, indent=1))
        return
    unit = "sqrt(area)" if normalize == "area" else "geodesic diameter"
    for f, ev in zip(map_files, evs, strict=True):
        prefix = f"{f}: " if len(maps) > 1 else ""
        click.echo(
            f"{prefix}mean geodesic error {100 * ev.mean:.3f} (x100, normalised by {unit}; "
            f"{len(gt.on_a)} points, heat-method geodesics)"
        )
        if gt.on_b_sym is not None:
            verdict = "a symmetric flip" if ev.is_flip else "not a symmetric flip"
            click.echo(
                f"{prefix}mirrored ground truth: mean error {100 * ev.errors_sym.mean():.3f}; {verdict}"
            )


@click.command("show")
@click.argument("source", type=click.Path(dir_okay=False))
@click.argument("target", type=click.Path(dir_okay=False))
@click.argument("map_file", metavar="MAP", type=click.Path(dir_okay=False))
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="PNG file to write.")
@click.option("--one-based", is_flag=True, help="MAP holds 1-based indices.")
@click.option(
    "--gt",
    "gt_pairs",
    type=click.Path(dir_okay=False),
    default=None,
    help="Ground truth (as for `sfop eval --gt`): adds a panel of per-point geodesic error.",
)
@click.option(
    "--view",
    nargs=2,
    type=float,
    default=(10.0, 0.0),
    show_default=True,
    help="Camera elevation and azimuth in degrees.",
)
@force_option
@user_errors
def show_cmd(source, target, map_file, output, one_based, gt_pairs, view, force):
    """Picture of a map: TARGET coloured by position, SOURCE through MAP, side by side.

    Rendered off-screen (needs matplotlib: pip install 'sfop[viz]'). A correct map
    shows the same colours at the same body parts; a flip shows them mirrored.

    \b
    Examples:
      sfop show examples/a.off examples/b.off map.txt -o pair.png
      sfop show a.off b.off map.txt -o pair.png --gt gt.txt --view 20 -60
    """
    Va, Fa = sfop.read_mesh(source)
    Vb, Fb = sfop.read_mesh(target)
    p2p = sfop.read_map(map_file, len(Va), len(Vb), one_based=one_based)
    check_output(output, force)
    Na, Nb = unit_area(Va, Fa)[0], unit_area(Vb, Fb)[0]
    cb = viz.position_colors(Nb)
    panels = [("source (through the map)", Na, Fa, viz.transfer_colors(p2p, cb)), ("target", Nb, Fb, cb)]
    if gt_pairs:
        gt = read_pair_ground_truth(len(Va), len(Vb), pairs=gt_pairs)
        ev = geodesic_error(p2p, Vb, Fb, gt.on_a, gt.on_b)
        errors = viz.error_colors(len(Va), gt.on_a, ev.errors)
        panels.append((f"error (mean {100 * ev.mean:.2f})", Na, Fa, errors))
    viz.render_panels(panels, output, elev=view[0], azim=view[1])
