"""Exceptions raised by sfop for bad input.

Every user-facing error is an :class:`InputError` (or a subclass) whose message is
one line naming the offending file (or JSON path) and the problem. The command line
prints that line and exits with status 1; library users can catch it.
"""


class InputError(ValueError):
    """Bad user input: a mesh, a filter-bank file, a parameter or an output path."""


class MeshError(InputError):
    """A mesh file that cannot be read or is unfit for matching."""


class FilterBankError(InputError):
    """A filter-bank schedule that is malformed or inconsistent."""


class SpectrumError(InputError):
    """The eigensolver failed on a mesh."""
