"""How good a point map looks without ground truth, as properties of the two surfaces.

The contest between hypotheses, the trigger of the reverse direction and the
acceptance of a flip correction compare maps of one pair. Their scores must not
reward a map that sends many vertices onto few (short image edges), and must not
depend on how either surface is triangulated. Both scores here are integrals
over the surfaces, computed in the low frequencies of the spectra, where a fine
and a coarse mesh of one surface agree:

- :func:`dirichlet_ratio`: the Dirichlet energy on a of b's coordinates pulled back
  through the map, over their energy on b, both low-passed on the first k
  eigenfunctions. The Dirichlet energy is invariant under isometries, so an
  isometric map scores 1 whatever the poses; a tear (a part sent to the wrong
  place) adds energy along its seam; a map that folds b's surface onto less of
  it scores below 1.
- :func:`coverage_defect`: the low frequencies of the area that the map carries
  onto b, ``|| int_a phi_j^b o T ||`` for j = 1..k (phi_0 is the constant): 0 for
  an area-preserving map, about ``sqrt(k)`` for a map onto one point, and the
  share of b's area left uncovered by a map onto part of b.

:class:`MapScore` holds both; :attr:`MapScore.value` (lower is better) is what maps
are ranked by.
"""

import dataclasses

import numpy as np

from .constants import COVERAGE_K, DESCRIPTOR_BAND, DIRICHLET_K


@dataclasses.dataclass(frozen=True)
class MapScore:
    """The two scores of a point map a -> b (see the module docstring)."""

    dirichlet: float
    coverage: float

    @property
    def value(self):
        """Ranking key, lower is better: the Dirichlet ratio plus the coverage defect.

        Both are dimensionless and 0 (coverage) or 1 (Dirichlet) for an isometry;
        a collapse lowers the first by less than it raises the second.
        """
        return self.dirichlet + self.coverage


def dirichlet_ratio(spec_a, spec_b, p2p, k=DIRICHLET_K, samples=None, area=None):
    """Low-passed Dirichlet energy of b's coordinates pulled back to a, over theirs on b.

    spec_a, spec_b : :class:`sfop.spectrum.Spectrum` (unit area). p2p : (n_a,)
    vertices of b. k : eigenfunctions of each shape (capped at their spectra).
    samples, area : optional (m,) vertices of a and the area each stands for (summing
        to a's, :func:`sfop.sampling.sample_area`): the ratio of the map of those samples,
        its integrals on a by that quadrature; ``p2p`` then (m,).
    """
    k = min(int(k), spec_a.k, spec_b.k)
    Y = spec_b.vertices[np.asarray(p2p, dtype=np.int64)]
    Ea = spec_a.evecs[:, :k] if samples is None else spec_a.evecs[samples, :k]
    ca = Ea.T @ ((spec_a.mass if area is None else area)[:, None] * Y)
    cb = spec_b.evecs[:, :k].T @ (spec_b.mass[:, None] * spec_b.vertices)
    return float((spec_a.evals[:k, None] * ca**2).sum() / (spec_b.evals[:k, None] * cb**2).sum())


def coverage_defect(spec_a, spec_b, p2p, k=COVERAGE_K, area=None):
    """``|| int_a phi_j^b o T ||`` over j = 1..k-1: 0 when the map carries a's area evenly onto b.

    spec_a, spec_b : unit-area spectra; p2p : (n_a,) vertices of b. area : optional
    (m,) the area of a that each entry of ``p2p`` stands for (a map of samples of a).
    """
    k = min(int(k), spec_b.k)
    w = spec_a.mass if area is None else area
    return float(np.linalg.norm(spec_b.evecs[np.asarray(p2p, dtype=np.int64), 1:k].T @ w))


def descriptor_residual(shape_a, shape_b, p2p, band=DESCRIPTOR_BAND, samples=None, area=None):
    """How far the map moves each point's local descriptors: 0 when it keeps them.

    The highest ``band`` share of the WKS energies (local features: toes and heels,
    face and back of the head), each standardised on its own shape (area-weighted
    mean 0, variance 1); the area-weighted mean squared difference between a's
    descriptors and those of their images, over 2 (about 1 for a random map). An
    isometry keeps them, its mirror image too (they are intrinsic); a body turned front
    to back, nearly as smooth as the right map, does not.

    shape_a, shape_b : :class:`sfop.Shape` (spectra and descriptors); p2p : (n_a,) vertices of b.
    samples, area : optional (m,) vertices of a and the area each stands for (summing to
        a's): the residual of the map of those samples, ``p2p`` then (m,).
    """
    E = shape_a.descriptors.shape[1]
    lo = E - max(1, int(round(band * E)))
    Da, Db = (_standard(s.descriptors[:, lo:], s.spectrum.mass) for s in (shape_a, shape_b))
    if samples is not None:
        Da = Da[samples]
    diff = ((Da - Db[np.asarray(p2p, dtype=np.int64)]) ** 2).mean(axis=1)
    return float((shape_a.spectrum.mass if area is None else area) @ diff / 2)


def _standard(D, mass):
    mu = mass @ D
    sd = np.sqrt(mass @ (D - mu) ** 2)
    return (D - mu) / np.where(sd > 0, sd, 1.0)


def map_score(spec_a, spec_b, p2p, samples=None, area=None):
    """The :class:`MapScore` of a point map a -> b (working-mesh vertices); with
    ``samples`` and ``area`` (see :func:`dirichlet_ratio`), of a map of samples of a."""
    return MapScore(
        dirichlet_ratio(spec_a, spec_b, p2p, samples=samples, area=area),
        coverage_defect(spec_a, spec_b, p2p, area=area),
    )
