"""sfop: classical non-rigid shape matching by Spectral Filter Operator Preservation.

Data flow, one module per step::

    io.read_mesh -> spectrum.spectrum -> descriptors.wks -> fmap.descriptor_fmap
    -> pointmap.pointmap_from_fmap -> refine.refine (filters.Schedule)
    -> symmetry.orientation_field / pipeline.correct_flips (partial flips) -> io.write_map

``pipeline.match`` runs it all.
"""
from .errors import InputError, MeshError, FilterBankError, SpectrumError
from .io import read_mesh, validate_mesh, write_map, read_map
from .spectrum import Spectrum, spectrum, laplacian
from .descriptors import wks
from .fmap import descriptor_fmap, orientation_operators
from .pointmap import fmap_from_pointmap, invert_map, nearest_neighbors, pointmap_from_fmap
from .filters import (Schedule, Stage, load_schedule, load_preset, preset_names,
                      get_schedule, meyer, heat, jacobi_basis, pcd_coefficients)
from .refine import sfop_mask, refine
from .symmetry import orientation_field, map_stretch
from .pipeline import Shape, MatchResult, prepare, initial_fmap, match, correct_flips, symmetry_map

__all__ = [
    "InputError", "MeshError", "FilterBankError", "SpectrumError",
    "read_mesh", "validate_mesh", "write_map", "read_map",
    "Spectrum", "spectrum", "laplacian", "wks", "descriptor_fmap", "orientation_operators",
    "nearest_neighbors", "pointmap_from_fmap", "fmap_from_pointmap", "invert_map",
    "Schedule", "Stage", "load_schedule", "load_preset", "preset_names", "get_schedule",
    "meyer", "heat", "jacobi_basis", "pcd_coefficients", "sfop_mask", "refine",
    "orientation_field", "map_stretch",
    "Shape", "MatchResult", "prepare", "initial_fmap", "match", "correct_flips", "symmetry_map",
]

__version__ = "0.1.0"
