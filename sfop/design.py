"""Refinement schedules of the default's form, as a few numbers (:class:`Design`).

A design is a ZoomOut warm-up over growing sizes, then at most one bank over growing
sizes up to its last size and a few iterations there. The bank is a Meyer bank of some
number of filters, or a Jacobi bank: the least-squares fit of that Meyer bank in the
orthonormal Jacobi basis (degree :data:`sfop.constants.FIT_ORDER`, a = b = -1/2), each
coefficient of degree l multiplied by ``damping ** l``: below 1 the filters are smoother
and the refinement mask's band wider (a weaker penalty on the off-diagonal frequencies),
above 1 sharper. :func:`design_of` reads the design of a schedule of that form (the
default, fast, nonisometric and zoomout presets), :meth:`Design.stages` writes one back,
:meth:`Design.neighbours` are the moves of :func:`sfop.fit.fit`'s search.
"""

import dataclasses
import functools

import numpy as np

from .constants import FIT_ORDER
from .filters import jacobi_basis, meyer, parse_schedule

BANKS = ("none", "meyer", "jacobi")
MAX_FILTERS = 12
MAX_ITERATIONS = 5


@functools.lru_cache(maxsize=64)
def jacobi_meyer(filters, damping, order=FIT_ORDER, a=-0.5, b=-0.5):
    """Coefficients (filters, order + 1) of the Jacobi bank that fits the Meyer bank of
    ``filters`` filters on [0, lam_max] (least squares), degree l damped by ``damping ** l``."""
    x = np.linspace(-1.0, 1.0, 2001)
    basis = jacobi_basis(x, a, b, order)
    w = np.linalg.lstsq(basis.T, meyer((x + 1) / 2, filters, 1.0).T, rcond=None)[0].T
    return w * damping ** np.arange(order + 1)


@dataclasses.dataclass(frozen=True)
class Design:
    """A schedule of the default's form.

    warm_start, warm_stop, warm_step : the ZoomOut warm-up's sizes.
    bank : "none" (the warm-up only), "meyer" or "jacobi". filters : the bank's filters.
    damping : a Jacobi bank's damping of degree l, ``damping ** l``.
    size : the bank's last size; grow : how many sizes, ``size_step`` apart, the bank
        grows through up to ``size`` (0: it starts there); iterations : more at ``size``.
    """

    warm_start: int
    warm_stop: int
    warm_step: int
    bank: str = "none"
    filters: int = 6
    damping: float = 1.0
    size: int = 0
    grow: int = 0
    size_step: int = 10
    iterations: int = 1

    def label(self):
        """One line: the design as a reader would say it."""
        warm = f"ZoomOut {self.warm_start}->{self.warm_stop} (step {self.warm_step})"
        if self.bank == "none":
            return warm
        bank = f"{self.filters} {'Meyer' if self.bank == 'meyer' else 'Jacobi'} filters"
        if self.bank == "jacobi":
            bank += f" (damping {self.damping:g})"
        grow = f" over {self.first}->{self.size} (step {self.size_step})" if self.grow else ""
        return f"{warm}, {bank}{grow}, {self.iterations} iteration(s) at {self.size}"

    @property
    def first(self):
        """The bank's first size."""
        return self.size - (self.grow - 1) * self.size_step if self.grow else self.size

    def valid(self, k):
        """Whether the design is a schedule on spectra of ``k`` eigenpairs."""
        ok = 2 <= self.warm_start <= self.warm_stop <= k and self.warm_step >= 1
        if self.bank == "none":
            return ok
        return (
            ok
            and self.bank in BANKS
            and 2 <= self.filters <= MAX_FILTERS
            and self.first > self.warm_stop
            and self.size <= k
            and self.grow >= 0
            and 1 <= self.iterations <= MAX_ITERATIONS
            and 0.2 <= self.damping <= 2.0
        )

    def cost(self):
        """Nominal nearest-neighbour work: the sum of the sizes of its steps."""
        warm = sum(range(self.warm_start, self.warm_stop + 1, self.warm_step))
        if self.bank == "none":
            return warm
        grow = sum(self.size - i * self.size_step for i in range(self.grow))
        return warm + grow + self.iterations * self.size

    def _bank(self):
        if self.bank == "meyer":
            return {"family": "meyer", "filters": self.filters}
        w = jacobi_meyer(self.filters, round(self.damping, 6))
        return {
            "family": "jacobi",
            "a": -0.5,
            "b": -0.5,
            "order": FIT_ORDER,
            "filters": self.filters,
            "coefficients": np.round(w, 8).tolist(),
        }

    def stages(self):
        """The schedule's stages as JSON objects (docs/schedules.md)."""
        out = [{"family": "zoomout", "sizes": _progression(self.warm_start, self.warm_stop, self.warm_step)}]
        if self.bank == "none":
            return out
        bank = self._bank()
        if self.grow:
            out.append(dict(bank, sizes=_progression(self.first, self.size, self.size_step)))
        out.append(dict(bank, sizes=self.size, iterations=self.iterations))
        return out

    def with_warm(self, stop):
        """The design with the warm-up up to ``stop``, the bank then growing from above it."""
        grow = self.grow
        if self.bank != "none" and grow:
            grow = min(grow, max(0, (self.size - stop - 1) // self.size_step + 1))
        return dataclasses.replace(self, warm_stop=stop, grow=grow)

    def neighbours(self, k):
        """The designs one move away that are valid on ``k`` eigenpairs: the warm-up's and
        the bank's last sizes about 20% either way, the bank's family, filters, damping,
        growth and iterations."""
        step = self.warm_step
        move = max(step, step * round(0.2 * self.warm_stop / step))
        out = [self.with_warm(self.warm_stop + s) for s in (-move, move)]
        if self.bank == "none":
            # a bank just above the warm-up, or up to twice its size; a Jacobi bank undamped
            # and damped at once: a smooth bank adds little of the penalty a sharp one adds
            for size in (self.warm_stop + self.size_step, 2 * self.warm_stop):
                size = min(k, size)
                grow = max(0, (size - self.warm_stop) // self.size_step - 1)
                for bank, damping in (("meyer", 1.0), ("jacobi", 1.0), ("jacobi", 0.5)):
                    out.append(
                        Design(
                            self.warm_start,
                            self.warm_stop,
                            step,
                            bank,
                            6,
                            damping,
                            size,
                            grow,
                            self.size_step,
                            2,
                        )
                    )
        else:
            smove = max(self.size_step, self.size_step * round(0.2 * self.size / self.size_step))
            out += [dataclasses.replace(self, bank=b) for b in BANKS if b not in ("none", self.bank)]
            out += [dataclasses.replace(self, bank="none")]
            out += [dataclasses.replace(self, filters=self.filters + s) for s in (-1, 1)]
            out += [dataclasses.replace(self, iterations=self.iterations + s) for s in (-1, 1)]
            out += [dataclasses.replace(self, grow=g) for g in {0, max(0, self.grow - 2), self.grow + 2}]
            for s in (-smove, smove):
                grow = max(0, min(self.grow, (self.size + s - self.warm_stop) // self.size_step))
                out.append(dataclasses.replace(self, size=self.size + s, grow=grow))
            if self.bank == "jacobi":
                out += [dataclasses.replace(self, damping=round(self.damping * f, 4)) for f in (0.8, 1.25)]
        seen, keep = {self}, []
        for d in out:
            if d.bank == "none":
                d = Design(d.warm_start, d.warm_stop, d.warm_step, size_step=self.size_step)
            if d not in seen and d.valid(k):
                seen.add(d)
                keep.append(d)
        return keep


def _progression(start, stop, step):
    return stop if start == stop else {"start": start, "stop": stop, "step": step}


def design_of(schedule):
    """The :class:`Design` of a :class:`sfop.filters.Schedule` of the default's form (None
    when it has another form): a ZoomOut warm-up over evenly spaced sizes, then at most
    one Meyer bank over evenly spaced sizes and iterations at its last."""
    st = schedule.stages
    if not st or st[0].family != "zoomout" or st[0].iterations != 1 or not _even(st[0].sizes):
        return None
    w = st[0].sizes
    warm = dict(warm_start=w[0], warm_stop=w[-1], warm_step=w[1] - w[0] if len(w) > 1 else 1)
    if len(st) == 1:
        return Design(**warm)
    bank = st[1:]
    if len(bank) > 2 or any(s.family != "meyer" or s.params != bank[0].params for s in bank):
        return None
    if bank[0].params.get("lambda_max") != "own" or bank[0].params.get("bidirectional"):
        return None
    last = bank[-1]
    if len(last.sizes) != 1 or (len(bank) == 2 and (bank[0].iterations != 1 or not _even(bank[0].sizes))):
        return None
    size = last.sizes[0]
    grow, step = 0, 10
    if len(bank) == 2:
        g = bank[0].sizes
        if g[-1] != size:
            return None
        grow, step = len(g), (g[1] - g[0] if len(g) > 1 else 10)
    return Design(
        **warm,
        bank="meyer",
        filters=bank[0].params["filters"],
        size=size,
        grow=grow,
        size_step=step,
        iterations=last.iterations,
    )


def _even(sizes):
    return len(sizes) == 1 or len(set(np.diff(sizes).tolist())) == 1 and sizes[1] > sizes[0]


def init_block(schedule):
    """A schedule's ``init`` block as JSON (docs/schedules.md), as parsed."""
    out = dict(schedule.init)
    if "candidates" in out:
        out["candidates"] = [{k: v for k, v in c.items() if v is not None} for c in out["candidates"]]
    return out


def schedule_json(design, base, name, description, record=None):
    """The schedule object (JSON) of ``design`` with ``base``'s ``init`` block, and the fit's
    ``record`` under ``"fit"``."""
    out = {"name": name, "description": description, "init": init_block(base), "stages": design.stages()}
    if record is not None:
        out["fit"] = record
    return out


def schedule_of(design, base, name, description=""):
    """The :class:`sfop.filters.Schedule` of :func:`schedule_json` (no record)."""
    return parse_schedule(schedule_json(design, base, name, description), name)
