"""What :func:`sfop.match` returns: the map, the contest behind it, the time spent."""

import contextlib
import dataclasses
import time

import numpy as np


@dataclasses.dataclass
class Timings:
    """Seconds spent in each stage of :func:`sfop.match` (``write`` is filled by the CLI)."""

    read: float = 0.0
    spectrum_a: float = 0.0
    spectrum_b: float = 0.0
    sampling: float = 0.0
    init: float = 0.0
    refine: float = 0.0
    unflip: float = 0.0
    write: float = 0.0
    total: float = 0.0

    @contextlib.contextmanager
    def stage(self, name):
        """Add the seconds spent inside the ``with`` block to stage ``name``."""
        t = time.perf_counter()
        try:
            yield
        finally:
            setattr(self, name, getattr(self, name) + time.perf_counter() - t)

    def items(self):
        """(stage, seconds) pairs, in stage order."""
        return [(f.name, getattr(self, f.name)) for f in dataclasses.fields(self)]


@dataclasses.dataclass
class MatchResult:
    """Output of :func:`sfop.match`.

    p2p : (n_a,) int64, the vertex of b matched to each vertex of a.
    fmap : (k, k) the final functional map (coefficients on b -> on a).
    fmap_init : (k0, k0) the initial functional map (None when p2p_init was given;
        the transpose of b -> a's when the winning hypothesis came from that direction).
    timings : :class:`Timings`.
    p2p_init : (n_a,) int64, the point map the refinement of the winning hypothesis
        started from (input vertices), to refine the same start with another
        schedule (``match(..., p2p_init=result.p2p_init)``); None when the
        refinement ran on samples (its start is then a map of the samples only).
    hypotheses : the :class:`sfop.ranking.Hypothesis` list of the contest, in the
        order refined (empty when no contest ran).
    chosen : index of the returned map's hypothesis in ``hypotheses`` (None: no contest).
    unsure : why the map may be wrong, one sentence each with the scores (empty when
        nothing is suspicious; see :meth:`sfop.ranking.Ranking.doubts`). Also logged
        as warnings.
    merged : the :class:`sfop.ranking.Merged` candidates of the contest: those that
        had become the same map as an earlier hypothesis after the schedule's first stage.
    stopped : the turned probe as :class:`sfop.ranking.Stopped` when it stopped after
        the schedule's first stage (it could no longer be a doubt), else empty.
    confidence : :class:`sfop.ranking.Confidence` of the returned map, with the scores
        that produced it (None when no contest ran).
    coverage : :class:`sfop.partial.Coverage`: whether a side looks like a part of the
        other (then a doubt too).
    """

    p2p: np.ndarray
    fmap: np.ndarray
    fmap_init: np.ndarray
    timings: Timings
    p2p_init: np.ndarray = None
    hypotheses: list = dataclasses.field(default_factory=list)
    unsure: list = dataclasses.field(default_factory=list)
    chosen: int = None
    merged: list = dataclasses.field(default_factory=list)
    stopped: list = dataclasses.field(default_factory=list)
    confidence: object = None
    coverage: object = None

    @property
    def winner(self):
        """The :class:`sfop.ranking.Hypothesis` whose map was returned (None when no contest ran)."""
        return None if self.chosen is None else self.hypotheses[self.chosen]

    def report(self):
        """A JSON-ready dict: ``unsure``, ``confidence`` (None when no contest ran), the
        ``hypotheses`` with their scores (the returned one marked ``chosen``), the
        ``merged`` candidates, the ``stopped`` probe, the ``coverage`` (part or whole) and the
        ``timings`` in seconds."""
        return {
            "unsure": list(self.unsure),
            "confidence": None if self.confidence is None else self.confidence.report(),
            "hypotheses": [
                {
                    "direction": h.direction,
                    "k0": h.k0,
                    "orientation": h.orientation,
                    "flipped": bool(h.flipped),
                    "mirrored": round(h.mirrored, 4),
                    "dirichlet": round(h.quality.dirichlet, 4),
                    "coverage": round(h.quality.coverage, 4),
                    "descriptor": round(h.descriptor, 4),
                    "turned": bool(h.turned),
                    "parts": round(h.parts, 4),
                    "source": h.source,
                    "landmarks_missed": h.misses,
                    "samples": h.n_samples,
                    "chosen": i == self.chosen,
                }
                for i, h in enumerate(self.hypotheses)
            ],
            "merged": [dataclasses.asdict(m) for m in self.merged],
            "stopped": [dataclasses.asdict(m) for m in self.stopped],
            "coverage": None if self.coverage is None else self.coverage.report(),
            "timings": {name: round(sec, 3) for name, sec in self.timings.items()},
        }
