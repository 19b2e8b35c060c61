"""``sfop check``, ``sfop filters`` and ``sfop presets``: inputs and schedules, inspected."""

import json
import sys

import click
import numpy as np

import sfop
from sfop import check, viz

from .common import check_output, force_option, user_errors


@click.command("check")
@click.argument("mesh", type=click.Path(dir_okay=False))
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON.")
@user_errors
def check_cmd(mesh, as_json):
    """Report a mesh's (or point cloud's) counts and defects; exit 0 if it is fit for matching, else 1.

    \b
    Examples:
      sfop check scan.ply
      sfop check scan.off --json
    """
    r = check.report(mesh)
    click.echo(json.dumps(r, indent=1) if as_json else "\n".join(check.report_lines(mesh, r)))
    sys.exit(0 if r["fit"] else 1)


@click.group("filters")
def filters_group():
    """Inspect filter banks: presets or JSON schedules."""


@filters_group.command("show")
@click.argument("bank")
@user_errors
def filters_show(bank):
    """Print a preset or JSON schedule as text, with filter values on a grid.

    \b
    Examples:
      sfop filters show meyer
      sfop filters show examples/custom_bank.json
    """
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
@click.option(
    "--against",
    default=None,
    metavar="BANK",
    help="Another schedule (a preset name or a JSON file) drawn beside it, e.g. the default.",
)
@force_option
@user_errors
def filters_plot(bank, output, against, force):
    """Plot each stage's filters h_s(lambda), its penalty mask sum_s (h_s(l_i) - h_s(l_j))^2
    and its refinement mask.

    \b
    Examples:
      sfop filters plot meyer -o bank.png
      sfop filters plot fitted.json --against default -o fitted.png
    """
    sched = sfop.get_schedule(bank)
    other = None if against is None else sfop.get_schedule(against)
    check_output(output, force)
    viz.plot_bank(sched, output, against=other)


@click.command("presets")
def presets_cmd():
    """List the shipped refinement presets, one line each."""
    for name in sfop.preset_names():
        click.echo(f"{name:<10} {sfop.load_preset(name).description}")
