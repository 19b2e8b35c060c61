"""``sfop prepare`` and ``sfop batch``: collections of shapes and pairs."""

import logging
import os
import sys

import click

from sfop import batch
from sfop.parallel import jobs_count
from sfop.shape import load_surface, prepare_timed

from .common import (
    cache_option,
    k_option,
    laplacian_option,
    match_options,
    one_based_option,
    shape_jobs_option,
    user_errors,
    verbosity,
)

log = logging.getLogger("sfop")


@click.command("prepare")
@click.argument("meshes", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "--cache",
    "cache_dir",
    required=True,
    type=click.Path(file_okay=False),
    envvar="SFOP_CACHE",
    help="Folder to store the spectra in (created if missing); also $SFOP_CACHE.",
)
@k_option
@laplacian_option
@shape_jobs_option
@user_errors
@verbosity
def prepare_cmd(meshes, cache_dir, k, laplacian, jobs, verbose, quiet):
    """Compute and cache the spectrum and descriptors of each mesh once.

    \b
    Examples:
      sfop prepare shapes/*.off --cache spectra/
      sfop prepare shapes/*.off --cache spectra/ --jobs 4
      SFOP_CACHE=spectra/ sfop match shapes/a.off shapes/b.off -o map.txt
    """
    step = jobs_count(jobs, len(meshes))
    for i in range(0, len(meshes), step):  # a few at a time: only those are held in memory
        chunk = meshes[i : i + step]
        surfaces = [load_surface(p) for p in chunk]
        prepared = prepare_timed(surfaces, step, k=k, cache_dir=cache_dir, laplacian=laplacian)
        for path, p in zip(chunk, prepared, strict=True):
            log.info("%s: %.2f s", path, p.seconds)


@click.command("batch")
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
@click.option(
    "-j",
    "--jobs",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Processes that match pairs at once.",
)
@click.option("--shard", default=None, help="Run only part I of N (1-based), e.g. --shard 3/8.")
@one_based_option
@cache_option
@click.option(
    "--gt-dir",
    type=click.Path(file_okay=False, exists=True),
    default=None,
    help="Folder of STEM.vts ground truth (1-based, FAUST_r/TOSCA_r layout): the summary "
    "then holds each pair's mean geodesic error (x100, sqrt-area).",
)
@click.option(
    "--landmarks-dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Folder of landmark files, STEM.txt per shape: one vertex a line (0-based unless "
    "--one-based), row l of every file the same landmark, as in .vts files. A pair whose two "
    "shapes have files is matched with them; a shape without a file matches without.",
)
@click.option("--force", is_flag=True, help="Recompute and overwrite pairs whose map exists.")
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="Run the pairs on a Dask distributed scheduler (e.g. tcp://10.0.0.5:8786; "
    "needs pip install 'sfop[dask]'); --out and --cache must be visible to its workers.",
)
@click.option(
    "--collection-check/--no-collection-check",
    default=True,
    show_default=True,
    help="After the pairwise maps, check them against each other where the pairs share shapes "
    "(a shape with three partners or more, two of them matched): a map that disagrees with "
    "the rest of the collection is reported unsure (summary status 'doubted'). Runs here, "
    "after the pairs, over every pair of the list whose map exists (a few seconds for 55 maps); "
    "not with --shard (run once more without it).",
)
@click.option(
    "--consistent",
    is_flag=True,
    help="Check as --collection-check does and replace the maps that disagree with the rest "
    "of the collection (re-derived through another shape, refined); the summary says which "
    "and why (after sharded runs: once more without --shard).",
)
@user_errors
@verbosity
@match_options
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
    landmarks_dir,
    force,
    scheduler,
    collection_check,
    consistent,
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
      sfop batch --all-pairs scans/*.ply --out maps/ --jobs 2 --consistent
      sfop batch --all-pairs shapes/*.off --out maps/ --no-collection-check
      sfop batch --template tpl.off scans/*.off --out maps/ --landmarks-dir landmarks/
      sfop batch pairs.txt --out /shared/maps --cache /shared/spectra --scheduler tcp://head:8786
    """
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
            eta = f"{int(eta) // 60}m{int(eta) % 60:02d}s"
            click.echo(f"\r[{done}/{total}] failures {failures}, ETA {eta} ", err=True, nl=False)

    records, skipped = batch.run_batch(
        pairs,
        out_dir,
        options,
        cache_dir=cache_dir,
        jobs=jobs,
        one_based=one_based,
        progress=progress,
        gt_dir=gt_dir,
        force=force,
        scheduler=scheduler,
        consistent=consistent,
        landmarks_dir=landmarks_dir,
        check=collection_check and not shard,  # a shard holds part of the evidence
    )
    if show:
        click.echo("", err=True)
    matched = [r for r in records if r["status"] in ("ok", "failed")]
    failed = [r for r in matched if r["status"] == "failed"]
    replaced = {r["pair"]: r for r in records if r["status"] == "replaced"}
    for r in failed:
        click.echo(f"sfop: failed {r['pair']}: {r['error']}", err=True)
    doubted = [r for r in records if r["status"] == "doubted"]
    for r in matched + doubted:  # the pair's own doubts, then the collection check's
        for line in r.get("unsure", []):
            click.echo(f"sfop: unsure {r['pair']}: {line}", err=True)
    for r in records:
        if r["status"] == "replaced":
            click.echo(f"sfop: replaced {r['pair']}: {r['reason']}", err=True)
        elif r["status"] == "kept":
            click.echo(f"sfop: kept {r['pair']}: {r['reason']}", err=True)
        elif r["status"] == "undecided":
            click.echo(f"sfop: undecided {r['shape']}: {r.get('error') or r['reason']}", err=True)
    if not quiet:
        # each pair's last map: a replaced map's error is the replacement's
        last = {r["pair"]: r for r in matched if r["status"] == "ok"} | replaced
        errs = [r["geodesic_error"] for r in last.values() if r.get("geodesic_error") is not None]
        mean = f"; mean geodesic error {sum(errs) / len(errs):.3f} over {len(errs)} pairs" if errs else ""
        fixed = f", {len(replaced)} replaced by --consistent" if consistent else ""
        if doubted:
            fixed += f", {len(doubted)} doubted by the collection"
        click.echo(
            f"{len(matched) - len(failed)} matched, {len(failed)} failed, {skipped} already done"
            f"{fixed}; summary in {os.path.join(out_dir, batch.SUMMARY)}{mean}"
        )
    sys.exit(1 if failed else 0)
