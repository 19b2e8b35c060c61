"""sfop: classical non-rigid shape matching by Spectral Filter Operator Preservation.

The public API is the names below; each step of the data flow has a module of
its own, for those who compose the steps themselves::

    io.read_mesh -> shape.prepare (repair, spectrum, descriptors.wks)
    -> init.rank_initial_maps (fmap, pointmap) -> refine.refine (filters.Schedule)
    -> symmetry.correct_flips -> pipeline.match (the hypothesis contest) -> io.write_map
    -> collection.check_collection (a batch's maps checked against each other)
    fit.fit (design.Design): a schedule fitted to training pairs (``sfop fit``)

``sfop.match`` runs it all for one pair.
"""

from .collection import check_collection
from .errors import FilterBankError, InputError, MeshError, SpectrumError
from .evaluate import geodesic_error
from .filters import Schedule, get_schedule, load_preset, load_schedule, preset_names
from .io import read_ground_truth, read_map, read_mesh, read_point_cloud, write_map
from .options import MatchOptions
from .pipeline import match
from .result import MatchResult
from .shape import Shape, prepare

__all__ = [
    "FilterBankError",
    "InputError",
    "MatchOptions",
    "MatchResult",
    "MeshError",
    "Schedule",
    "Shape",
    "SpectrumError",
    "check_collection",
    "geodesic_error",
    "get_schedule",
    "load_preset",
    "load_schedule",
    "match",
    "prepare",
    "preset_names",
    "read_ground_truth",
    "read_map",
    "read_mesh",
    "read_point_cloud",
    "write_map",
]

__version__ = "0.1.0"
