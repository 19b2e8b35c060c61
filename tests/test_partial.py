"""Part or whole: a side whose boundary is long for its area is a part, and the match says so."""

import numpy as np
import pytest

import sfop
from sfop.constants import PART_BOUNDARY
from sfop.geometry import icosphere
from sfop.partial import Coverage, boundary_ratio, coverage


def grid(n=8):
    """The unit square as an n x n grid of quads split in two: boundary 4, area 1."""
    x, y = np.meshgrid(np.linspace(0, 1, n + 1), np.linspace(0, 1, n + 1))
    V = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    i = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    F = np.r_[np.c_[i, i + 1, i + n + 2], np.c_[i, i + n + 2, i + n + 1]]
    return V, F


def test_the_boundary_ratio_is_the_boundary_length_over_the_root_of_the_area():
    V, F = grid()
    assert boundary_ratio(V, F) == pytest.approx(4.0)
    assert boundary_ratio(3.0 * V + 1.0, F) == pytest.approx(4.0)  # no unit: the same at any scale
    assert boundary_ratio(V, F[::-1]) == pytest.approx(4.0)  # nor any face order
    assert boundary_ratio(*icosphere(2)) == 0.0  # closed


def test_the_side_above_the_limit_is_the_part():
    assert Coverage(0.0, 2.0).part == "b" and Coverage(2.0, 0.0).part == "a"
    assert Coverage(2.0, 3.0).part == "both" and Coverage(0.0, 0.18).part == ""
    assert Coverage(None, 2.0).part == "b" and Coverage(2.0, None).part == "a"  # a cloud is not measured
    assert Coverage(PART_BOUNDARY, 0.0).part == ""  # at the limit: whole
    assert Coverage(0.0, 0.18).doubt() is None
    assert Coverage(1.234, 0.0).doubt() == (
        f"the source looks like a part of the target (boundary 1.23 sqrt(area) against 0.00, limit "
        f"{PART_BOUNDARY}); sfop matches whole shapes, so the map stretches the part over the whole"
    )


def test_a_part_matched_onto_its_whole_is_doubted(example_paths):
    V, F = sfop.read_mesh(example_paths[0])
    keep = F[V[F].mean(axis=1)[:, 0] < np.median(V[:, 0])]  # the faces on one side of a plane
    used = np.unique(keep)
    remap = np.full(len(V), -1)
    remap[used] = np.arange(len(used))
    part = sfop.prepare((V[used], remap[keep]))
    whole = sfop.prepare(example_paths[1])
    assert coverage(part, whole).part == "a" and coverage(whole, whole).part == ""
    res = sfop.match(part, whole, init={"turned": False, "recombine": False}, directions="forward")
    assert res.unsure[-1].startswith("the source looks like a part of the target (boundary ")
    assert res.confidence.level == "low" and res.confidence.value == 0.0
    assert res.report()["coverage"]["part"] == "a"
    back = sfop.match(whole, part, init={"turned": False, "recombine": False}, directions="forward")
    assert back.unsure[-1].startswith("the target looks like a part of the source")


def test_two_whole_shapes_are_no_part(example_paths):
    res = sfop.match(*example_paths)
    assert res.coverage.part == "" and res.coverage.boundary_a == 0.0 and res.coverage.boundary_b == 0.0
    assert not any("part of" in u for u in res.unsure)
    cloud = sfop.prepare((sfop.read_mesh(example_paths[1])[0], None))
    assert cloud.cloud and coverage(cloud, cloud).boundary_a is None
