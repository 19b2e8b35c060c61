"""What every command shares: error handling, logging, output checks and the options.

The options that decide a map are not declared here: :func:`options_decorator`
builds them from :class:`sfop.options.MatchOptions`, the one declaration, for
``sfop match`` and ``sfop batch`` alike.
"""

import dataclasses
import functools
import logging
import os
import sys
import time

import click

import sfop
from sfop import io
from sfop.errors import InputError
from sfop.options import MatchOptions

log = logging.getLogger("sfop")
STARTED = time.perf_counter()  # the command's start, for the wall time of `sfop match -v`


def user_errors(fn):
    """Turn sfop.InputError into one stderr line and exit status 1."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except InputError as exc:
            click.echo(f"sfop: error: {exc}", err=True)
            sys.exit(1)
        except MemoryError:
            click.echo("sfop: error: out of memory", err=True)
            sys.exit(1)

    return wrapper


def verbosity(fn):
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


def check_output(path, force):
    """Refuse to overwrite an existing output unless --force; check it can be written."""
    if not force and os.path.lexists(path):
        raise InputError(f"{path}: output exists; use --force to overwrite it")
    io.check_writable(path)


force_option = click.option(
    "--force", is_flag=True, help="Overwrite output files that exist (default: refuse)."
)
one_based_option = click.option(
    "--one-based", is_flag=True, help="Write 1-based vertex indices (and read landmark files as 1-based)."
)
cache_option = click.option(
    "--cache",
    "cache_dir",
    type=click.Path(file_okay=False),
    envvar="SFOP_CACHE",
    help="Folder of cached spectra (see `sfop prepare`); also $SFOP_CACHE.",
)


def _jobs(ctx, param, value):
    """'auto' or an integer >= 1, as given on the command line."""
    if value == "auto":
        return value
    if not value.isdigit() or int(value) < 1:
        raise click.BadParameter(f"expected 'auto' or an integer >= 1, got {value!r}")
    return int(value)


shape_jobs_option = click.option(
    "-j",
    "--jobs",
    default="auto",
    show_default=True,
    callback=_jobs,
    help="Processes that prepare shapes (spectrum, descriptors) at once, sharing the BLAS "
    "threads (auto: one per BLAS thread allowed, $OMP_NUM_THREADS or the cores).",
)


def _count(ctx, param, value):
    """'auto' or a non-negative integer, as given on the command line."""
    if value == "auto":
        return value
    if not value.isdigit():
        raise click.BadParameter(
            f"expected 'auto' or a non-negative integer, got {value!r}", param_hint="/".join(param.opts)
        )
    return int(value)


def _sentence(doc):
    return doc[0].upper() + doc[1:] + "."


def _click_options(f):
    """The click options of one :class:`MatchOptions` field (its metadata's flag)."""
    flag, doc = f.metadata["flag"], f.metadata["doc"]
    if flag.kind == "schedule":
        preset, filters = [flag.flags[i : i + 2] for i in (0, 2)]
        return [
            click.option(
                *preset,
                "preset",
                default=None,
                metavar="NAME",
                help="Refinement preset (see `sfop presets`).",
            ),
            click.option(
                *filters,
                "filters_file",
                default=None,
                type=click.Path(dir_okay=False),
                help="Refinement schedule as a JSON file (format in docs/schedules.md).",
            ),
        ]
    common = {"help": _sentence(doc)}
    if flag.kind == "count":
        return [
            click.option(
                *flag.flags,
                f.name,
                default=str(f.default),
                show_default=True,
                callback=_count,
                metavar="N|auto",
                **common,
            )
        ]
    if flag.kind == "size":
        return [click.option(*flag.flags, f.name, type=click.IntRange(min=2), default=f.default, **common)]
    if flag.kind == "choice":
        shown = f.default is not None
        kind = click.Choice(list(flag.choices))
        return [click.option(*flag.flags, f.name, type=kind, default=f.default, show_default=shown, **common)]
    if flag.kind == "switch":
        return [click.option(*flag.flags, f.name, default=f.default, show_default=True, **common)]
    raise ValueError(f"{f.name}: unknown flag kind {flag.kind!r}")


def options_decorator(cls):
    """A decorator that gives a command every option of ``cls`` (a :class:`MatchOptions`)
    with a ``metadata["flag"]``; the command receives them as one ``options`` value of ``cls``.

    ``--preset`` and ``--filters`` (one of them) give the schedule, read and checked
    before any work.
    """
    fields = [f for f in dataclasses.fields(cls) if f.init and f.metadata.get("flag") is not None]
    names = [f.name for f in fields if f.metadata["flag"].kind != "schedule"]

    def decorate(fn):
        @functools.wraps(fn)
        def wrapper(*args, preset=None, filters_file=None, **kwargs):
            if preset and filters_file:
                raise click.UsageError("give either --preset or --filters, not both")
            values = {name: kwargs.pop(name) for name in names}
            schedule = (
                sfop.load_schedule(filters_file) if filters_file else sfop.load_preset(preset or "default")
            )
            return fn(*args, options=cls(filters=schedule, **values), **kwargs)

        for f in reversed(fields):
            for option in reversed(_click_options(f)):
                wrapper = option(wrapper)
        return wrapper

    return decorate


match_options = options_decorator(MatchOptions)


def field_option(name):
    """The click option of one :class:`MatchOptions` field, for commands that take it alone."""
    (option,) = _click_options(MatchOptions.__dataclass_fields__[name])
    return option


k_option = field_option("k")
laplacian_option = field_option("laplacian")
