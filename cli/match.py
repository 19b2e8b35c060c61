"""``sfop match``: one pair."""

import json
import logging
import os
import time

import click

import sfop
from sfop import io, viz
from sfop.errors import InputError
from sfop.landmarks import read_landmarks
from sfop.shape import load_surface

from .common import (
    STARTED,
    cache_option,
    check_output,
    force_option,
    match_options,
    one_based_option,
    shape_jobs_option,
    user_errors,
    verbosity,
)

log = logging.getLogger("sfop")


@click.command("match")
@click.argument("source", type=click.Path(dir_okay=False))
@click.argument("target", type=click.Path(dir_okay=False))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="Map file: line i holds the vertex of TARGET matched to vertex i of SOURCE.",
)
@click.option(
    "--landmarks",
    "landmarks_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="Known correspondences: one 'i j' a line (a vertex of SOURCE, its partner on TARGET; "
    "0-based unless --one-based; # comments). One or two settle a left/right or front/back "
    "question; more help pairs that are far from isometric.",
)
@one_based_option
@cache_option
@shape_jobs_option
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
    "'unsure' (why the map may be wrong, empty when nothing is suspicious), 'confidence' "
    "(0-1, a level high/medium/low, and the scores behind it), the candidates "
    "'merged' into an earlier hypothesis (the same map after the first stage), the turned "
    "probe when it 'stopped' after the first stage, and the timings.",
)
@force_option
@user_errors
@verbosity
@match_options
def match_cmd(
    source,
    target,
    output,
    landmarks_file,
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
    line), matched with the point-cloud Laplacian (robust-laplacian).

    \b
    Examples:
      sfop match examples/a.off examples/b.off -o map.txt
      sfop match scan_points.ply template.off -o map.txt --colored colored/
      sfop match a.ply b.ply -o map.txt --preset meyer -k 128 --fmap C.txt -v
      sfop match a.off b.off -o map.txt --filters my_bank.json --one-based
      sfop match scan.ply template.off -o map.txt --json > report.json
      sfop match gorilla.off man.off -o map.txt --landmarks pairs.txt

    A map sfop is unsure of (scores close between different maps, or every map
    poor) is said on stderr ("unsure: ...") and in the --json report, with the
    map's confidence (also shown with -v). A few landmarks (--landmarks) decide
    what the geometry cannot.
    """
    surfaces = [load_surface(source), load_surface(target)]
    landmarks = None
    if landmarks_file:
        landmarks = read_landmarks(landmarks_file, *(s.n_input for s in surfaces), one_based=one_based)
    outputs = [output] + ([fmap_out] if fmap_out else [])
    if colored_dir:
        try:
            os.makedirs(colored_dir, exist_ok=True)
        except OSError as exc:
            raise InputError(f"{colored_dir}: cannot create folder ({exc.strerror})") from None
        colored = viz.colored_paths(colored_dir, source, target)
        outputs += list(colored)
    for path in outputs:  # every output checked before any computation
        check_output(path, force)
    res = sfop.match(*surfaces, landmarks=landmarks, cache_dir=cache_dir, jobs=jobs, options=options)
    with res.timings.stage("write"):
        io.write_map(output, res.p2p, one_based=one_based)
        if fmap_out:
            io.write_matrix(fmap_out, res.fmap)
        if colored_dir:
            (a, b) = surfaces
            viz.write_colored_pair(colored, a.vertices, a.faces, b.vertices, b.faces, res.p2p)
    if as_json:
        click.echo(json.dumps(dict(res.report(), source=source, target=target, output=output), indent=1))
    if res.confidence is not None:
        c = res.confidence
        log.info(
            "confidence %s (%.2f): Dirichlet ratio %.3f, coverage defect %.3f, rival gap %s",
            c.level,
            c.value,
            c.dirichlet,
            c.coverage,
            "none" if c.gap is None else f"{c.gap:.3f}",
        )
    for name, sec in res.timings.items():
        log.info("%-11s %7.3f s", name, sec)
    log.info("%-11s %7.3f s (since the command started)", "wall", time.perf_counter() - STARTED)
