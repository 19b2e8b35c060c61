"""The ``sfop`` command group; each family of commands lives in a module of its own.

User errors (``sfop.InputError``) print one line ``sfop: error: ...`` on stderr
and exit with status 1; usage errors exit with status 2 (click's convention).
"""

import gc

import click

from .collections import batch_cmd, prepare_cmd
from .evaluate import eval_cmd, show_cmd
from .fit import fit_cmd
from .info import check_cmd, filters_group, presets_cmd
from .match import match_cmd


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
      sfop fit train_pairs.txt --gt-dir corres/ -o bank.json --jobs 2
      sfop presets
    """


for command in (
    match_cmd,
    eval_cmd,
    prepare_cmd,
    batch_cmd,
    fit_cmd,
    check_cmd,
    show_cmd,
    filters_group,
    presets_cmd,
):
    main.add_command(command)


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
