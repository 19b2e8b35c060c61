"""Part or whole: whether one surface of a pair looks like a part of the other.

A scan seen from one side, with holes or cut off by the field of view has a boundary;
a whole shape has none, or the rim of a small hole. The boundary length of the working
mesh over the square root of its area (:func:`boundary_ratio`) does not depend on the
scale or the triangulation: a side whose ratio is above
:data:`sfop.constants.PART_BOUNDARY` is a part (:class:`Coverage`). sfop matches whole
shapes: it stretches a part over the whole, and says so (a doubt of the match).
"""

import dataclasses
import math

import numpy as np

from .constants import PART_BOUNDARY
from .geometry import edge_table, face_areas


def boundary_ratio(V, F, boundary=None, area=None):
    """The length of the boundary of the mesh (V, F) (its edges in one face only) over the
    square root of its area; 0 for a closed mesh. ``boundary`` ((e, 2) those edges) and
    ``area`` (the total) where the caller has them already."""
    F = np.asarray(F, dtype=np.int64)
    if boundary is None:
        edges, _, count = edge_table(F)
        boundary = edges[count == 1]
    length = float(np.linalg.norm(V[boundary[:, 0]] - V[boundary[:, 1]], axis=1).sum())
    return length / math.sqrt(float(face_areas(V, F).sum() if area is None else area))


@dataclasses.dataclass(frozen=True)
class Coverage:
    """What the surfaces of a pair say about a part.

    boundary_a, boundary_b : :func:`boundary_ratio` of each working mesh (None for a point
        cloud, whose boundary is not measured). limit : the ratio above which a side is a part.
    """

    boundary_a: float
    boundary_b: float
    limit: float = PART_BOUNDARY

    def _part(self, x):
        return x is not None and x > self.limit

    @property
    def part(self):
        """ "a" or "b": the side that is a part of the other; "both"; "" for two wholes."""
        a, b = self._part(self.boundary_a), self._part(self.boundary_b)
        return "both" if a and b else "a" if a else "b" if b else ""

    def doubt(self):
        """The sentence for the match's doubts, or None for two whole shapes."""
        if not self.part:
            return None
        ratios = f"boundary {self.boundary_a:.2f} sqrt(area) against {self.boundary_b:.2f}"
        if self.part == "both":
            return f"both shapes look like parts ({ratios}, limit {self.limit}); sfop matches whole shapes"
        side, other = ("source", "target") if self.part == "a" else ("target", "source")
        return (
            f"the {side} looks like a part of the {other} ({ratios}, limit {self.limit}); sfop "
            "matches whole shapes, so the map stretches the part over the whole"
        )

    def report(self):
        """A JSON-ready dict of the fields and ``part``."""
        return {**dataclasses.asdict(self), "part": self.part}


def coverage(sa, sb, limit=PART_BOUNDARY):
    """The :class:`Coverage` of two :class:`sfop.shape.Shape` (their working meshes)."""

    def ratio(s):
        if s.cloud:
            return None
        return round(boundary_ratio(s.spectrum.vertices, s.spectrum.faces), 4)

    return Coverage(ratio(sa), ratio(sb), limit)
