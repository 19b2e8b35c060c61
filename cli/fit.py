"""``sfop fit``: a refinement schedule fitted to training pairs (sfop.fit)."""

import datetime
import json
import logging
import os
import sys

import click

import sfop
from sfop import batch
from sfop import design as designs
from sfop import fit as fitting
from sfop.constants import FIT_COST, FIT_ROUNDS
from sfop.io import write_atomic

from .common import (
    cache_option,
    check_output,
    force_option,
    match_options,
    one_based_option,
    user_errors,
    verbosity,
)

log = logging.getLogger("sfop")


def _pairs(inputs, all_pairs, what):
    if all_pairs:
        if len(inputs) < 2:
            raise click.UsageError(f"{what}: --all-pairs needs two meshes or more")
        return batch.all_pairs(list(inputs))
    if len(inputs) != 1:
        raise click.UsageError(f"{what}: expected one pair-list file (or --all-pairs with meshes)")
    return batch.read_pairs(inputs[0])


@click.command("fit")
@click.argument("inputs", nargs=-1, required=True, type=click.Path(dir_okay=False))
@click.option(
    "-o",
    "--output",
    required=True,
    type=click.Path(dir_okay=False),
    help="Schedule JSON to write (read it back with --filters).",
)
@click.option("--all-pairs", is_flag=True, help="INPUTS are meshes: train on every unordered pair.")
@click.option(
    "--gt-dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Folder of STEM.vts ground truth (1-based, FAUST_r/TOSCA_r layout): the fit lowers the "
    "geodesic error of the training maps.",
)
@click.option(
    "--landmarks-dir",
    type=click.Path(file_okay=False),
    default=None,
    help="Folder of landmark files, STEM.txt per shape (as `sfop batch` reads them): pairs are "
    "matched with them; without --gt-dir the fit lowers the error at one held-out landmark per pair.",
)
@click.option(
    "--objective",
    type=click.Choice(["truth", "landmarks"]),
    default=None,
    help="What the fit lowers (default: truth with --gt-dir, else landmarks); with landmarks and "
    "--gt-dir, the ground truth only measures the --test pairs.",
)
@click.option(
    "--test",
    "test_file",
    type=click.Path(dir_okay=False),
    default=None,
    help="A pair list (as `sfop batch` reads it) matched with the base and the fitted schedule "
    "afterwards, as `sfop match` runs (contest included): the test split beside the training error.",
)
@click.option(
    "--max-cost",
    type=click.FloatRange(min=0.1),
    default=FIT_COST,
    show_default=True,
    help="A design's nominal refinement work (the sum of its steps' sizes) at most this many "
    "times the base's.",
)
@click.option(
    "--rounds",
    type=click.IntRange(min=1),
    default=FIT_ROUNDS,
    show_default=True,
    help="Rounds of the search at most (each tries every neighbour of the best design so far).",
)
@click.option(
    "-j",
    "--jobs",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Processes that refine pairs at once.",
)
@one_based_option
@cache_option
@force_option
@user_errors
@verbosity
@match_options
def fit_cmd(
    inputs,
    output,
    all_pairs,
    gt_dir,
    landmarks_dir,
    objective,
    test_file,
    max_cost,
    rounds,
    jobs,
    one_based,
    cache_dir,
    force,
    options,
    verbose,
    quiet,
):
    """Fit the refinement schedule to training pairs and write it as JSON.

    From the base schedule (--preset or --filters, default: default), a
    coordinate search over the warm-up's last size, the bank (none, Meyer or a
    Jacobi fit of Meyer with its damping), its filters, last size, growth and
    iterations lowers the mean error of the maps refined from sfop's own starts
    (with ground truth: the geodesic error; with landmarks only: the error at a
    held-out landmark). The schedule keeps the base's initial map; its "fit"
    block says what it was fitted on and its errors. No network, no GPU; spectra
    come from the cache.

    \b
    Examples:
      sfop fit pairs.txt --gt-dir corres/ -o bank.json --jobs 2
      sfop fit --all-pairs FAUST_r/off/tr_reg_0[0-7]*.off --gt-dir FAUST_r/corres -o bank.json
      sfop fit train.txt --landmarks-dir lm/ -p nonisometric -o bank.json --test test.txt --gt-dir corres/
      sfop match a.off b.off -o map.txt --filters bank.json
    """
    check_output(output, force)
    pairs = _pairs(inputs, all_pairs, "training pairs")
    tests = batch.read_pairs(test_file) if test_file else []
    data = fitting.Data(pairs, gt_dir, landmarks_dir, objective, one_based)
    test_data = None
    if tests:
        test_obj = "truth" if gt_dir else "landmarks"
        test_data = fitting.Data(tests, gt_dir, landmarks_dir, test_obj, one_based)
    show = not quiet and sys.stderr.isatty() or verbose

    def progress(what, done, total):
        if show:
            click.echo(f"\r{what}: [{done}/{total}] ", err=True, nl=done == total)

    base = options.filters
    train = fitting.prepare_pairs(data, options, cache_dir=cache_dir, jobs=jobs, progress=progress)
    res = fitting.fit(
        train, base, data.objective, jobs=jobs, progress=progress, rounds=rounds, max_cost=max_cost
    )
    name = os.path.splitext(os.path.basename(output))[0]
    design = res.design
    record = res.record(base.name, [p.name for p in pairs])
    record |= {"sfop": sfop.__version__, "date": datetime.date.today().isoformat()}
    if test_data is not None:
        shapes = {p for pr in pairs for p in (os.path.abspath(pr.source), os.path.abspath(pr.target))}
        shared = [p.name for p in tests if {os.path.abspath(p.source), os.path.abspath(p.target)} & shapes]
        test_pairs = fitting.load_pairs(test_data, options, cache_dir=cache_dir, jobs=jobs, progress=progress)
        fitted = designs.schedule_of(design, base, name, design.label())
        scores = fitting.test(test_pairs, {"base": base, "fitted": fitted}, options, jobs, progress)
        record["test"] = {
            "pairs": [p.name for p in tests],
            "measured_by": test_data.objective,
            "error": round(scores["fitted"].error, 4),
            "base_error": round(scores["base"].error, 4),
            "sharing_a_shape_with_training": shared,
        }
    what = "fitted" if res.fitted else f"the base's design kept ({base.name})"
    description = f"Fitted by sfop fit on {len(pairs)} pairs ({data.objective}): {design.label()}"
    out = designs.schedule_json(design, base, name, description, record)
    text = json.dumps(out, indent=1) + "\n"
    write_atomic(output, lambda fh: fh.write(text))
    unit = "geodesic error" if data.objective == "truth" else "held-out landmark error"
    lines = [
        f"{what}: {design.label()}",
        f"training {unit} {record['train']['error']:.3f} (base {res.base_final.error:.3f}) over "
        f"{len(pairs)} pairs, {len(res.trials)} designs tried in {res.seconds:.0f} s",
    ]
    if not res.fitted and res.best != res.base:
        lines.append(f"the best design tried, {res.best.label()}: {res.final.error:.3f} at every vertex")
    if test_data is not None:
        t = record["test"]
        note = f", {len(t['sharing_a_shape_with_training'])} sharing a shape with training" if shared else ""
        lines.append(
            f"test {'geodesic' if t['measured_by'] == 'truth' else 'held-out landmark'} error "
            f"{t['error']:.3f} (base {t['base_error']:.3f}) over {len(tests)} pairs{note}"
        )
    if not quiet:
        click.echo("\n".join(lines + [f"wrote {output}"]))
