"""The options of :func:`sfop.match`, declared once.

:class:`MatchOptions` is the one declaration: each field carries its default, its
check (:meth:`MatchOptions.__post_init__`) and, in its metadata, its help text
and how the command line spells it (:class:`Flag`). ``sfop match`` and ``sfop
batch`` build their options from these fields (``sfop_cli.common``), and
:func:`sfop.match` takes them as keywords: a new option is one new field.
"""

import dataclasses
import textwrap

import numpy as np

from .constants import CONTEST_SAMPLES, DEFAULT_SAMPLES, SAMPLE_THRESHOLD
from .errors import InputError
from .filters import DIRECTIONS, get_schedule
from .init import InitSettings
from .pointmap import NN_METHODS
from .ranking import ContestSettings
from .spectrum import LAPLACIANS, check_laplacian


@dataclasses.dataclass(frozen=True)
class Flag:
    """How an option is spelled on the command line.

    flags : the option's names (e.g. ``("--samples",)``). kind : "count" ("auto" or an
    integer >= 0), "size" (an integer >= 2), "choice" (one of ``choices``), "switch"
    (``--x/--no-x``) or "schedule" (``--preset NAME`` or ``--filters FILE``).
    """

    flags: tuple
    kind: str
    choices: tuple = ()


def _option(default, doc, flag=None, factory=None):
    meta = {"doc": doc, "flag": flag}
    if factory is not None:
        return dataclasses.field(default_factory=factory, metadata=meta)
    return dataclasses.field(default=default, metadata=meta)


@dataclasses.dataclass(frozen=True)
class MatchOptions:
    """Every option of :func:`sfop.match` that decides the map, checked once.

    ``filters`` is read into a :class:`sfop.filters.Schedule` here, so that a
    collection reads its schedule once; :attr:`init_settings` is the schedule's
    ``init`` block with ``init`` and ``directions`` applied.
    """

    filters: object = _option(
        "default",
        "the refinement schedule: a preset name (see `sfop presets`), a JSON path (format in "
        "docs/schedules.md), a dict or a Schedule",
        Flag(("-p", "--preset", "-f", "--filters"), "schedule"),
    )
    k: int = _option(
        None,
        "eigenpairs per shape (default: 200, or what the schedule needs if more; capped below "
        "the vertex count; use the same k to prepare and to match)",
        Flag(("-k",), "size"),
    )
    samples: object = _option(
        "auto",
        f"refine on this many farthest-point samples per shape (0: every vertex; auto: "
        f"{DEFAULT_SAMPLES} above {SAMPLE_THRESHOLD:,} vertices); the map returned is always dense",
        Flag(("--samples",), "count"),
    )
    contest_samples: object = _option(
        "auto",
        f"refine the competing hypotheses on this many samples per shape, then the best (and close "
        f"rivals) again, coarse to fine (0: each at the resolution of samples throughout; auto: "
        f"{CONTEST_SAMPLES} where that halves the nearest-neighbour work)",
        Flag(("--contest-samples",), "count"),
    )
    unflip: bool = _option(
        True,
        "look for a part of the map that is left/right mirrored (a partial symmetric flip) and "
        "undo it through the shapes' self-symmetries",
        Flag(("--unflip/--no-unflip",), "switch"),
    )
    directions: str = _option(
        None,
        "also match the target to the source and keep the better map: 'both' always, 'forward' "
        "never, 'auto' when the first map looks torn (default: the schedule's init block, auto "
        "for every preset)",
        Flag(("--directions",), "choice", DIRECTIONS),
    )
    laplacian: str = _option(
        "auto",
        "the operator of both shapes: cotan, robust (cotangent weights of mollified intrinsic "
        "lengths), delaunay (intrinsic Delaunay, robust-laplacian), auto (cotan, or "
        "robust where cotan is not valid)",
        Flag(("--laplacian",), "choice", LAPLACIANS),
    )
    init: dict = _option(
        None,
        "overrides of the schedule's init block (keys of sfop.init.InitSettings: k, "
        "descriptor_step, weights, orientation, candidates, refined, scored, directions, turned)",
    )
    nn_method: str = _option(
        "auto", "nearest-neighbour search: auto, kdtree or blas (blocked matrix products)"
    )
    contest: ContestSettings = _option(
        None,
        "the thresholds of the hypothesis contest (sfop.ranking.ContestSettings)",
        factory=ContestSettings,
    )
    init_settings: InitSettings = dataclasses.field(default=None, init=False, repr=False, compare=False)

    def __post_init__(self):
        schedule = get_schedule(self.filters)
        object.__setattr__(self, "filters", schedule)
        if self.k is not None and (not _is_int(self.k) or self.k < 2):
            raise InputError(f"k must be an integer >= 2, got {self.k!r}")
        for name in ("samples", "contest_samples"):
            _count(getattr(self, name), name)
        check_laplacian(self.laplacian)
        if not isinstance(self.unflip, (bool, np.bool_)):
            raise InputError(f"unflip must be True or False, got {self.unflip!r}")
        if self.directions is not None and self.directions not in DIRECTIONS:
            raise InputError(f"directions must be one of {', '.join(DIRECTIONS)}, got {self.directions!r}")
        if self.init is not None and not isinstance(self.init, dict):
            raise InputError(f"init must be a dict of init-block keys, got {type(self.init).__name__}")
        if self.nn_method not in NN_METHODS:
            raise InputError(f"nn_method must be one of {', '.join(NN_METHODS)}, got {self.nn_method!r}")
        if not isinstance(self.contest, ContestSettings):
            raise InputError(f"contest must be a ContestSettings, got {type(self.contest).__name__}")
        extra = {"directions": self.directions} if self.directions else None
        object.__setattr__(self, "init_settings", InitSettings.from_blocks(schedule.init, self.init, extra))

    @classmethod
    def names(cls):
        """The keyword names, in declaration order."""
        return [f.name for f in dataclasses.fields(cls) if f.init]

    def kwargs(self):
        """The options as keyword arguments of :func:`sfop.match`."""
        return {name: getattr(self, name) for name in self.names()}


def options_doc():
    """The numpydoc lines of every option (for :func:`sfop.match`'s docstring)."""
    lines = []
    for f in dataclasses.fields(MatchOptions):
        if f.init:
            lines += textwrap.wrap(
                f"{f.name} : {f.metadata['doc']}.", 84, initial_indent="    ", subsequent_indent="        "
            )
    return "\n".join(lines)


def _is_int(x):
    return isinstance(x, (int, np.integer)) and not isinstance(x, (bool, np.bool_))


def _count(value, name):
    if isinstance(value, str) and value == "auto":
        return value
    if not _is_int(value) or value < 0:
        raise InputError(f"{name} must be 'auto' or a non-negative integer, got {value!r}")
    return int(value)


def sample_count(samples, n_a, n_b):
    """Samples per shape of the refinement (0: every vertex), for meshes of n_a and n_b
    vertices: "auto" is :data:`sfop.constants.DEFAULT_SAMPLES` above
    :data:`sfop.constants.SAMPLE_THRESHOLD` vertices."""
    if isinstance(samples, str) and samples == "auto":
        return DEFAULT_SAMPLES if max(n_a, n_b) > SAMPLE_THRESHOLD else 0
    return _count(samples, "samples")


def contest_count(contest_samples, sizes):
    """Samples per shape for the contest, or 0 (refine every hypothesis at the run's
    resolution). ``sizes``: the vertex (or sample) counts of the run. "auto":
    :data:`sfop.constants.CONTEST_SAMPLES` where that cuts the nearest-neighbour
    work (the product of the counts) by half or more."""
    if isinstance(contest_samples, str) and contest_samples == "auto":
        n = CONTEST_SAMPLES
        return n if sizes[0] * sizes[1] >= 2 * n * n and min(sizes) > n else 0
    n = _count(contest_samples, "contest_samples")
    return n if n and min(sizes) > n else 0
