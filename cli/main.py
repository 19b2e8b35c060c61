"""``sfop``: a thin click layer over the sfop library.

User errors (``sfop.InputError``) print one line ``sfop: error: ...`` on stderr
and exit with status 1; usage errors exit with status 2 (click's convention).
"""

import functools
import gc
import json
import logging
import os
import sys
import time

import click

_T0 = time.perf_counter()
log = logging.getLogger("sfop")


def _user_errors(fn):
    """Turn sfop.InputError into one stderr line and exit status 1."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        from sfop.errors import InputError

        try:
            return fn(*args, **kwargs)
        except InputError as exc:
            click.echo(f"sfop: error: {exc}", err=True)
            sys.exit(1)
        except MemoryError:
            click.echo("sfop: error: out of memory", err=True)
            sys.exit(1)

    return wrapper


def _verbosity(fn):
    """-v / -q, and the one place where the command line configures logging."""

    @functools.wraps(fn)
    def wrapper(*args, verbose, quiet, **kwargs):
        level = logging.ERROR if quiet else (logging.INFO if verbose else logging.WARNING)
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("sfop: %(message)s"))
        log.handlers[:] = [handler]
        log.setLevel(level)
        log.propagate = False
        return fn(*args, verbose=verbose, quiet=quiet, **kwargs)

    wrapper = click.option("-q", "--quiet", is_flag=True, help="Print errors only.")(wrapper)
    return click.option("-v", "--verbose", is_flag=True, help="Print progress and per-stage timings.")(
        wrapper
    )


_force_option = click.option(
    "--force", is_flag=True, help="Overwrite output files that exist (default: refuse)."
)


def _check_output(path, force):
    """Refuse to overwrite an existing output unless --force; check it can be written."""
    from sfop import io
    from sfop.errors import InputError

    if not force and os.path.lexists(path):
        raise InputError(f"{path}: output exists; use --force to overwrite it")
    io.check_writable(path)


_k_option = click.option(
    "-k", "k", type=click.IntRange(min=2), default=None,
    help="Eigenpairs per shape (default: what the schedule needs, 200 for the default; "
         "capped below the vertex count; use the same -k with prepare and match).",
)  # fmt: skip
_cache_option = click.option(
    "--cache", "cache_dir", type=click.Path(file_okay=False), envvar="SFOP_CACHE",
    help="Folder of cached spectra (see `sfop prepare`); also $SFOP_CACHE.",
)  # fmt: skip
_laplacian_option = click.option(
    "--laplacian", type=click.Choice(["auto", "cotan", "robust", "delaunay"]), default="auto",
    show_default=True,
    help="auto: cotangent, or the robust (mollified intrinsic) Laplacian where it is not valid; "
         "delaunay: intrinsic Delaunay (needs pip install 'sfop[robust]').",
)  # fmt: skip
_one_based_option = click.option("--one-based", is_flag=True, help="Write 1-based vertex indices.")


def _jobs(ctx, param, value):
    """'auto' or an integer >= 1, as given on the command line."""
    if value == "auto":
        return value
    if not value.isdigit() or int(value) < 1:
        raise click.BadParameter(f"expected 'auto' or an integer >= 1, got {value!r}")
    return int(value)


_prepare_jobs_option = click.option(
    "-j", "--jobs", default="auto", show_default=True, callback=_jobs,
    help="Shapes to prepare (spectrum, descriptors) at once, in processes that share the "
         "BLAS threads (auto: one per BLAS thread allowed, $OMP_NUM_THREADS or the cores).",
)  # fmt: skip


def _match_options(fn):
    """Every option that changes the map, declared once for `sfop match` and `sfop batch`.

    The command receives them as one ``options`` value (:class:`sfop.pipeline.MatchOptions`).
    """
    decorators = [
        click.option("-p", "--preset", default=None,
                     help="Refinement preset (see `sfop presets`). Default: default."),
        click.option("-f", "--filters", "filters_file", default=None, type=click.Path(dir_okay=False),
                     help="Filter-bank schedule as a JSON file (format in docs/schedules.md)."),
        _k_option,
        click.option("--samples", default="auto", show_default=True,
                     help="Refine on N farthest-point samples per shape (0: all vertices; auto: "
                          "5000 above 10,000 vertices). The map written is always dense."),
        click.option("--contest-samples", default="auto", show_default=True,
                     help="Rank the competing initial maps refined on N samples per shape; refine "
                          "only the best (and close rivals) again, coarse to fine: on the N "
                          "samples up to the last size, at full resolution there (0: every one "
                          "at full resolution throughout; auto: 2000 where that halves the "
                          "work)."),
        click.option("--unflip/--no-unflip", default=True, show_default=True,
                     help="Look for a part of the map that is left/right mirrored (a partial "
                          "symmetric flip) and undo it through the shapes' self-symmetries."),
        click.option("--directions", type=click.Choice(["auto", "both", "forward"]), default=None,
                     help="Also match TARGET to SOURCE and keep the smoother of the two maps: "
                          "'both' always, 'forward' never, 'auto' (default) when the first map "
                          "looks torn."),
        _laplacian_option,
    ]  # fmt: skip

    @functools.wraps(fn)
    def wrapper(*args, preset, filters_file, k, samples, contest_samples, unflip, directions,
                laplacian, **kwargs):  # fmt: skip
        return fn(*args, options=_resolve_options(preset, filters_file, k, samples, unflip,
                                                  directions, laplacian, contest_samples),
                  **kwargs)  # fmt: skip

    for dec in reversed(decorators):
        wrapper = dec(wrapper)
    return wrapper


def _count_option(value, hint):
    """'auto' or a non-negative integer, as given on the command line."""
    if value == "auto":
        return value
    if not value.isdigit():
        raise click.BadParameter(f"expected 'auto' or a non-negative integer, got {value!r}",
                                 param_hint=hint)  # fmt: skip
    return int(value)


def _resolve_options(preset, filters_file, k, samples, unflip, directions, laplacian,
                     contest_samples="auto"):  # fmt: skip
    """The MatchOptions of the shared options; the schedule is read and checked here."""
    import sfop
    from sfop.options import MatchOptions

    if preset and filters_file:
        raise click.UsageError("give either --preset or --filters, not both")
    schedule = sfop.load_schedule(filters_file) if filters_file else sfop.load_preset(preset or "default")
    return MatchOptions(filters=schedule, k=k, samples=_count_option(samples, "--samples"),
                        contest_samples=_count_option(contest_samples, "--contest-samples"),
                        laplacian=laplacian, unflip=unflip,
                        directions=directions)  # fmt: skip


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="sfop")
def main():
    """sfop: dense correspondences between non-rigid 3D shapes.

    \b
    Examples:
      sfop match examples/a.off examples/b.off -o map.txt
      sfop match a.off b.off -o map.txt --preset zoomout --one-based
      sfop match a.off b.off -o map.txt --filters examples/custom_bank.json
      sfop eval a.off b.off map.txt --gt-a a.vts --gt-b b.vts
      sfop presets
    """


@main.command("match")
@click.argument("source", type=click.Path(dir_okay=False))
@click.argument("target", type=click.Path(dir_okay=False))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="Map file: line i holds the vertex of TARGET matched to vertex i of SOURCE.",
)
@_one_based_option
@_cache_option
@_prepare_jobs_option
@click.option(
    "--colored",
    "colored_dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Also write SOURCE and TARGET as PLY with vertex colours (target by position, "
    "source through the map) into this folder, for MeshLab or Blender.",
)
@click.option(
    "--fmap",
    "fmap_out",
    type=click.Path(dir_okay=False),
    default=None,
    help="Also write the final functional map (k x k, text).",
)
@click.option(
    "--json",
    "as_json",
    is_flag=True,
    help="Print a JSON report on stdout: the hypotheses with their scores, the one chosen, "
    "'unsure' (why the map may be wrong, empty when nothing is suspicious), the candidates "
    "'merged' into an earlier hypothesis (the same map after the first stage) and the timings.",
)
@_force_option
@_user_errors
@_verbosity
@_match_options
def match_cmd(
    source,
    target,
    output,
    one_based,
    cache_dir,
    jobs,
    colored_dir,
    fmap_out,
    as_json,
    force,
    options,
    verbose,
    quiet,
):
    """Match SOURCE to TARGET (OFF, PLY, OBJ or STL) and write the point map.

    Either may be a point cloud (a PLY without faces, or XYZ: "x y z [nx ny nz]" per
    line), matched with the point-cloud Laplacian (pip install 'sfop[robust]').

    \b
    Examples:
      sfop match examples/a.off examples/b.off -o map.txt
      sfop match scan_points.ply template.off -o map.txt
      sfop match a.ply b.ply -o map.txt --preset meyer -k 128 --fmap C.txt -v
      sfop match a.off b.off -o map.txt --filters my_bank.json --one-based
      sfop match scan.ply template.off -o map.txt --json > report.json

    A map sfop is unsure of (scores close between different maps, or every map
    poor) is said on stderr ("unsure: ...") and in the --json report.
    """
    import sfop
    from sfop import io

    _check_output(output, force)
    if fmap_out:
        _check_output(fmap_out, force)
    res = sfop.match(source, target, cache_dir=cache_dir, jobs=jobs, **options.kwargs())
    t = time.perf_counter()
    io.write_map(output, res.p2p, one_based=one_based)
    if fmap_out:
        io.write_matrix(fmap_out, res.fmap)
    if colored_dir:
        _write_colored(colored_dir, source, target, res.p2p, force)
    res.timings.write = time.perf_counter() - t
    if as_json:
        click.echo(json.dumps(dict(res.report(), source=source, target=target, output=output), indent=1))
    for name, sec in res.timings.items():
        log.info("%-11s %7.3f s", name, sec)
    log.info("%-11s %7.3f s (since the command started)", "wall", time.perf_counter() - _T0)


def _ground_truth(path, base, n_a, n_b):
    """(idx_a, idx_b) from one ground-truth file, checked against the vertex counts."""
    from sfop import io
    from sfop.errors import InputError

    ia, ib = io.ground_truth_pairs(io.read_ground_truth(path, base))
    if ia.min() < 0 or ia.max() >= n_a:
        raise InputError(f"{path}: ground-truth index out of range for the source ({n_a} vertices)")
    if ib.min() < 0 or ib.max() >= n_b:
        raise InputError(f"{path}: ground-truth index out of range for the target ({n_b} vertices)")
    return ia, ib


def _vertex_list(path, base, n, side):
    """The vertices of a one-column ground-truth file (a .vts), checked against the count."""
    from sfop import io
    from sfop.errors import InputError

    table = io.read_ground_truth(path, base)
    if table.shape[1] != 1:
        raise InputError(f"{path}: expected one vertex index per line, got {table.shape[1]} columns")
    idx = table[:, 0]
    if idx.min() < 0 or idx.max() >= n:
        raise InputError(f"{path}: ground-truth index out of range for the {side} ({n} vertices)")
    return idx


@main.command("eval")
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
@_force_option
@_user_errors
@_verbosity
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

    Geodesics are heat-method distances on TARGET, from the ground-truth points only.
    Errors are printed x100 (the published tables' unit).

    \b
    Examples:
      sfop eval examples/a.off examples/b.off map.txt --gt examples/gt.txt
      sfop eval a.off b.off zoomout.txt meyer.txt --gt gt.txt --plot curves.png
      sfop eval tr_reg_080.off tr_reg_081.off map.txt --gt-a tr_reg_080.vts \\
          --gt-b tr_reg_081.vts --gt-b-sym tr_reg_081.sym.vts --json
    """
    import sfop
    from sfop.errors import InputError
    from sfop.evaluate import Geodesics, geodesic_error

    if gt_pairs and (gt_a or gt_b):
        raise click.UsageError("give either --gt or --gt-a/--gt-b, not both")
    if not gt_pairs and not (gt_a and gt_b):
        raise click.UsageError("ground truth needed: --gt PAIRS or both --gt-a and --gt-b")
    Va = sfop.io.read_surface(source)[0]  # the source may be a point cloud
    Vb, Fb = sfop.read_mesh(target)  # geodesics need the target's triangles
    maps = [sfop.read_map(f, len(Va), len(Vb), one_based=one_based) for f in map_files]
    if plot_out:
        _check_output(plot_out, force)
    if gt_pairs:
        ia, ib = _ground_truth(gt_pairs, gt_base, len(Va), len(Vb))
    else:
        ia = _vertex_list(gt_a, gt_base, len(Va), "source")
        ib = _vertex_list(gt_b, gt_base, len(Vb), "target")
        if len(ia) != len(ib):
            raise InputError(f"{gt_b}: {len(ib)} ground-truth rows but {gt_a} has {len(ia)}")
    isym = None
    if gt_b_sym:
        isym = _vertex_list(gt_b_sym, gt_base, len(Vb), "target")
        if len(isym) != len(ib):
            raise InputError(f"{gt_b_sym}: expected {len(ib)} in-range rows like the ground truth")
    geo = Geodesics(Vb, Fb)
    evs = [geodesic_error(p2p, Vb, Fb, ia, ib, gt_b_sym=isym, normalize=normalize, geo=geo) for p2p in maps]
    if plot_out:
        from sfop import viz

        curves = []
        for f, ev in zip(map_files, evs):
            c = ev.summary()["curve"]
            curves.append((os.path.basename(f), c["thresholds"], c["share"]))
        viz.plot_curves(curves, plot_out)
    if as_json:
        out = [dict(ev.summary(), map=f) for f, ev in zip(map_files, evs)]
        click.echo(json.dumps(out[0] if len(out) == 1 else out, indent=1))
        return
    for f, ev in zip(map_files, evs):
        prefix = f"{f}: " if len(maps) > 1 else ""
        click.echo(
            f"{prefix}mean geodesic error {100 * ev.mean:.3f} (x100, normalised by "
            f"{'sqrt(area)' if normalize == 'area' else 'geodesic diameter'}; "
            f"{len(ia)} points, heat-method geodesics)"
        )
        if isym is not None:
            verdict = "a symmetric flip" if ev.is_flip else "not a symmetric flip"
            click.echo(
                f"{prefix}mirrored ground truth: mean error {100 * ev.errors_sym.mean():.3f}; {verdict}"
            )


@main.command("prepare")
@click.argument("meshes", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "--cache",
    "cache_dir",
    required=True,
    type=click.Path(file_okay=False),
    envvar="SFOP_CACHE",
    help="Folder to store the spectra in (created if missing); also $SFOP_CACHE.",
)
@_k_option
@_laplacian_option
@_prepare_jobs_option
@_user_errors
@_verbosity
def prepare_cmd(meshes, cache_dir, k, laplacian, jobs, verbose, quiet):
    """Compute and cache the spectrum and descriptors of each mesh once.

    \b
    Examples:
      sfop prepare shapes/*.off --cache spectra/
      sfop prepare shapes/*.off --cache spectra/ --jobs 4
      SFOP_CACHE=spectra/ sfop match shapes/a.off shapes/b.off -o map.txt
    """
    from sfop.parallel import jobs_count
    from sfop.shape import load_surface, prepare_timed

    step = jobs_count(jobs, len(meshes))
    for i in range(0, len(meshes), step):  # a few at a time: only those are held in memory
        chunk = meshes[i : i + step]
        prepared = prepare_timed([load_surface(p) for p in chunk], step, k=k, cache_dir=cache_dir,
                                 laplacian=laplacian)  # fmt: skip
        for path, p in zip(chunk, prepared):
            log.info("%s: %.2f s", path, p.seconds)


@main.command("batch")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "--out",
    "out_dir",
    required=True,
    type=click.Path(file_okay=False),
    help="Folder for the maps (NAME.txt) and summary.jsonl.",
)
@click.option("--all-pairs", is_flag=True, help="INPUTS are meshes: match every unordered pair.")
@click.option(
    "--template",
    type=click.Path(dir_okay=False),
    default=None,
    help="INPUTS are meshes: match each one to this template.",
)
@click.option("-j", "--jobs", type=click.IntRange(min=1), default=1, show_default=True, help="Processes.")
@click.option("--shard", default=None, help="Run only part I of N (1-based), e.g. --shard 3/8.")
@_one_based_option
@_cache_option
@click.option(
    "--gt-dir",
    type=click.Path(file_okay=False, exists=True),
    default=None,
    help="Folder of STEM.vts ground truth (1-based, FAUST_r/TOSCA_r layout): the summary "
    "then holds each pair's mean geodesic error (x100, sqrt-area).",
)
@click.option("--force", is_flag=True, help="Recompute and overwrite pairs whose map exists.")
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="Run the pairs on a Dask distributed scheduler (e.g. tcp://10.0.0.5:8786; "
    "needs pip install 'sfop[dask]'); --out and --cache must be visible to its workers.",
)
@_user_errors
@_verbosity
@_match_options
def batch_cmd(
    inputs,
    out_dir,
    all_pairs,
    template,
    jobs,
    shard,
    one_based,
    cache_dir,
    gt_dir,
    force,
    scheduler,
    options,
    verbose,
    quiet,
):
    """Match many pairs: from a pair list, all pairs, or against a template.

    A pair list has one 'source target [name]' per line (spaces or commas; paths
    relative to the list's folder). Every option of `sfop match` that changes
    the map applies to each pair. Pairs whose map exists are skipped (unless
    --force), so a killed batch resumes. A failing pair is recorded in
    OUT/summary.jsonl and the batch goes on; the exit status is 1 if any pair failed.

    \b
    Examples:
      sfop batch pairs.txt --out maps/ --jobs 2
      sfop batch --all-pairs shapes/*.off --out maps/ --cache spectra/ --preset fast
      sfop batch --template tpl.off scans/*.ply --out maps/ --shard $SLURM_ARRAY_TASK_ID/16
      sfop batch --all-pairs FAUST_r/off/tr_reg_08*.off --out maps/ --gt-dir FAUST_r/corres
      sfop batch pairs.txt --out /shared/maps --cache /shared/spectra --scheduler tcp://head:8786
    """
    from sfop import batch

    if all_pairs and template:
        raise click.UsageError("give either --all-pairs or --template, not both")
    if all_pairs:
        pairs = batch.all_pairs(list(inputs))
    elif template:
        pairs = batch.template_pairs(template, list(inputs))
    else:
        if len(inputs) != 1:
            raise click.UsageError("expected one pair-list file (or --all-pairs / --template with meshes)")
        pairs = batch.read_pairs(inputs[0])
    if shard:
        pairs = batch.shard(pairs, shard)
    show = not quiet and sys.stderr.isatty() or verbose

    def progress(done, total, failures, eta):
        if show:
            click.echo(f"\r[{done}/{total}] failures {failures}, ETA {int(eta) // 60}m{int(eta) % 60:02d}s ",
                       err=True, nl=False)  # fmt: skip

    records, skipped = batch.run_batch(pairs, out_dir, options, cache_dir=cache_dir, jobs=jobs,
                                       one_based=one_based, progress=progress, gt_dir=gt_dir,
                                       force=force, scheduler=scheduler)  # fmt: skip
    if show:
        click.echo("", err=True)
    failed = [r for r in records if r["status"] != "ok"]
    for r in failed:
        click.echo(f"sfop: failed {r['pair']}: {r['error']}", err=True)
    for r in records:
        for line in r.get("unsure", []):
            click.echo(f"sfop: unsure {r['pair']}: {line}", err=True)
    if not quiet:
        errs = [r["geodesic_error"] for r in records if r.get("geodesic_error") is not None]
        mean = f"; mean geodesic error {sum(errs) / len(errs):.3f} over {len(errs)} pairs" if errs else ""
        click.echo(
            f"{len(records) - len(failed)} matched, {len(failed)} failed, {skipped} already done; "
            f"summary in {os.path.join(out_dir, batch.SUMMARY)}{mean}"
        )
    sys.exit(1 if failed else 0)


@main.command("check")
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@_user_errors
def check_cmd(mesh, as_json):
    """Report a mesh's (or point cloud's) counts and defects; exit 0 if it is fit for matching, else 1.

    \b
    Examples:
      sfop check scan.ply
      sfop check scan.off --json
    """
    import sfop
    from sfop.check import cloud_report, mesh_report

    if sfop.io.is_point_cloud(mesh):
        r = cloud_report(*sfop.io.read_point_cloud(mesh, validate=False))
        if as_json:
            click.echo(json.dumps(r, indent=1))
        else:
            normals = "normals from the file" if r["normals"] else "no normals (estimated when matched)"
            click.echo(f"{mesh}: point cloud, {r['points']} points, {normals}, "
                       f"repeated points {r['repeated_points']}")  # fmt: skip
            verdict = "fit for matching" if r["fit"] else "NOT fit for matching: " + "; ".join(r["problems"])
            click.echo(f"  {verdict}")
        sys.exit(0 if r["fit"] else 1)
    V, F = sfop.read_mesh(mesh, validate=False)
    r = mesh_report(V, F)
    if as_json:
        click.echo(json.dumps(r, indent=1))
    else:
        click.echo(
            f"{mesh}: {r['vertices']} vertices, {r['faces']} faces, {r['edges']} edges, "
            f"{r['components']} component(s), Euler characteristic {r['euler_characteristic']}, "
            f"area {r['area']:.6g}"
        )
        click.echo(
            f"  boundary loops {r['boundary_loops']}, non-manifold edges {r['non_manifold_edges']}, "
            f"non-manifold vertices {r['non_manifold_vertices']}, duplicated faces "
            f"{r['duplicated_faces']}, duplicated vertices {r['duplicated_vertices']}, degenerate "
            f"faces {r['degenerate_faces']}, unreferenced vertices {r['unreferenced_vertices']}"
        )
        if r["repairs"]:
            click.echo(
                f"  repaired on a working copy (the map keeps every input vertex): {'; '.join(r['repairs'])}"
            )
        verdict = "fit for matching" if r["fit"] else "NOT fit for matching: " + "; ".join(r["problems"])
        click.echo(f"  {verdict}" + (f" (note: {'; '.join(r['warnings'])})" if r["warnings"] else ""))
    sys.exit(0 if r["fit"] else 1)


@main.command("show")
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
@_force_option
@_user_errors
def show_cmd(source, target, map_file, output, one_based, gt_pairs, view, force):
    """Picture of a map: TARGET coloured by position, SOURCE through MAP, side by side.

    Rendered off-screen (needs matplotlib: pip install 'sfop[viz]'). A correct map
    shows the same colours at the same body parts; a flip shows them mirrored.

    \b
    Examples:
      sfop show examples/a.off examples/b.off map.txt -o pair.png
      sfop show a.off b.off map.txt -o pair.png --gt gt.txt --view 20 -60
    """
    import sfop
    from sfop import viz
    from sfop.geometry import unit_area

    Va, Fa = sfop.read_mesh(source)
    Vb, Fb = sfop.read_mesh(target)
    p2p = sfop.read_map(map_file, len(Va), len(Vb), one_based=one_based)
    _check_output(output, force)
    Na, Nb = unit_area(Va, Fa)[0], unit_area(Vb, Fb)[0]
    cb = viz.position_colors(Nb)
    panels = [("source (through the map)", Na, Fa, viz.transfer_colors(p2p, cb)), ("target", Nb, Fb, cb)]
    if gt_pairs:
        from sfop.evaluate import geodesic_error

        ia, ib = _ground_truth(gt_pairs, "auto", len(Va), len(Vb))
        ev = geodesic_error(p2p, Vb, Fb, ia, ib)
        panels.append((f"error (mean {100 * ev.mean:.2f})", Na, Fa, viz.error_colors(len(Va), ia, ev.errors)))
    viz.render_panels(panels, output, elev=view[0], azim=view[1])


def _write_colored(folder, source, target, p2p, force=False):
    import sfop
    from sfop import viz
    from sfop.errors import InputError

    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as exc:
        raise InputError(f"{folder}: cannot create folder ({exc.strerror})") from None
    Va, Fa = sfop.read_mesh(source)
    Vb, Fb = sfop.read_mesh(target)
    cb = viz.position_colors(Vb)
    stem = lambda p: os.path.splitext(os.path.basename(p))[0]  # noqa: E731
    na, nb = stem(source), stem(target)
    if na == nb:
        na, nb = na + "_source", nb + "_target"
    for name in (na, nb):
        _check_output(os.path.join(folder, name + ".ply"), force)
    viz.write_colored_ply(os.path.join(folder, na + ".ply"), Va, Fa, viz.transfer_colors(p2p, cb))
    viz.write_colored_ply(os.path.join(folder, nb + ".ply"), Vb, Fb, cb)


@main.group("filters")
def filters_group():
    """Inspect filter banks: presets or JSON schedules."""


@filters_group.command("show")
@click.argument("bank")
@_user_errors
def filters_show(bank):
    """Print a preset or JSON schedule as text, with filter values on a grid.

    \b
    Examples:
      sfop filters show meyer
      sfop filters show examples/custom_bank.json
    """
    import numpy as np

    import sfop

    sched = sfop.get_schedule(bank)
    click.echo(f"{sched.name}: {sched.description}")
    if sched.init:
        click.echo(f"init: {json.dumps(sched.init)}")
    grid = np.linspace(0, 1, 11)
    for i, st in enumerate(sched.stages):
        params = {k: v for k, v in st.params.items() if k != "coefficients"}
        sizes = st.sizes if len(st.sizes) <= 6 else f"{st.sizes[0]}..{st.sizes[-1]} ({len(st.sizes)} sizes)"
        click.echo(
            f"stages[{i}]: {st.family}, sizes {sizes}, {st.iterations} iteration(s), {json.dumps(params)}"
        )
        H = st.bank(grid, 1.0)
        click.echo("  lambda/lambda_max " + " ".join(f"{x:6.2f}" for x in grid))
        for s, h in enumerate(H):
            click.echo(f"  h{s + 1:<16d} " + " ".join(f"{x:6.3f}" for x in h))


@filters_group.command("plot")
@click.argument("bank")
@click.option("-o", "--output", required=True, type=click.Path(dir_okay=False), help="PNG file to write.")
@_force_option
@_user_errors
def filters_plot(bank, output, force):
    """Plot each stage's filters h_s(lambda) and its mask sum_s (h_s(l_i) - h_s(l_j))^2.

    \b
    Examples:
      sfop filters plot meyer -o bank.png
    """
    import sfop
    from sfop import viz

    sched = sfop.get_schedule(bank)
    _check_output(output, force)
    viz.plot_bank(sched, output)


@main.command("presets")
def presets_cmd():
    """List the shipped refinement presets, one line each."""
    import sfop

    for name in sfop.preset_names():
        click.echo(f"{name:<10} {sfop.load_preset(name).description}")


def run():
    """The console script ``sfop``: :func:`main`, then every object the garbage collector
    tracks frozen, so that the interpreter's exit does not collect them all once more
    (after a match, 0.10-0.13 s of its exit, against 0.02 s frozen)."""
    try:
        main()
    finally:
        gc.freeze()


if __name__ == "__main__":  # pragma: no cover
    run()
