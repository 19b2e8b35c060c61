"""Step 4a: spectral filter banks h_1..h_S, and refinement schedules as data.

A *bank* is a function of the eigenvalues of one shape returning an (S, k)
array of filter values. Four families (plus Laplacian commutativity):

- ``heat``:    h_s(lam) = exp(-t_s lam); times absolute on unit-area shapes, or
               relative to lam_max (``"relative": true``, t_s / lam_max).
- ``meyer``:   the tight-frame Meyer bank of wavelet preservation (sum h^2 = 1 on
               [0, lam_max]).
- ``zoomout``: the ideal filter h = 1 on the stage's spectral size (ZoomOut).
- ``jacobi``:  h_s(x) = sum_l w_sl J_l^{a,b}(x), x = 2 lam / lam_max - 1, with the
               orthonormal Jacobi basis; w given directly or in the polynomial
               coefficient decomposition w_sl = alpha_sl prod_{i<=l} beta' tanh(gamma_i).
- ``laplacian``: h(lam) = lam + shift * lam_max (commutativity with the Laplacian).

``lam_max`` is each shape's own largest eigenvalue at the stage's spectral size
(``"lambda_max": "own"``, as in the wavelet-preservation code), the mean of the
two shapes' (``"mean"``), or a number.

A *schedule* (JSON, see docs/schedules.md) is a list of stages; each stage is a bank, the
spectral sizes it runs at and the iterations per size.
"""

import dataclasses
import json
import math
import os
from importlib import resources

import numpy as np

from .errors import FilterBankError


# ----------------------------------------------------------------------------- kernels
def _meyer_v(x):
    return x**4 * (35 - 84 * x + 70 * x**2 - 20 * x**3)


def meyer_scaling(x):
    """Meyer scaling kernel sf(x)."""
    x = np.asarray(x, dtype=np.float64)
    l1, l2 = 2.0 / 3.0, 4.0 / 3.0
    out = np.zeros_like(x)
    out[x < l1] = 1.0
    mid = (x >= l1) & (x < l2)
    out[mid] = np.cos(np.pi / 2 * _meyer_v(x[mid] / l1 - 1))
    return out


def meyer_wavelet(x):
    """Meyer wavelet kernel wav(x)."""
    x = np.asarray(x, dtype=np.float64)
    l1, l2, l3 = 2.0 / 3.0, 4.0 / 3.0, 8.0 / 3.0
    out = np.zeros_like(x)
    a = (x >= l1) & (x < l2)
    b = (x >= l2) & (x < l3)
    out[a] = np.sin(np.pi / 2 * _meyer_v(x[a] / l1 - 1))
    out[b] = np.cos(np.pi / 2 * _meyer_v(x[b] / l2 - 1))
    return out


def meyer(lam, n_filters, lam_max):
    """Meyer bank: (n_filters, k) values at eigenvalues ``lam``; sum of squares is 1 on [0, lam_max]."""
    lam = np.asarray(lam, dtype=np.float64)
    t = (4.0 / (3.0 * lam_max)) * 2.0 ** (n_filters - 2 - np.arange(n_filters - 1))
    rows = [meyer_scaling(t[0] * lam)] + [meyer_wavelet(tj * lam) for tj in t]
    return np.vstack(rows)


def heat(lam, times):
    """Heat bank exp(-t_s lam): (S, k)."""
    return np.exp(-np.outer(np.asarray(times, dtype=np.float64), lam))


def jacobi_basis(x, a, b, order, beta=None):
    """Orthonormal Jacobi polynomials J_0..J_L at x in [-1, 1]: (L+1, len(x)).

    With ``beta`` (L,) the recurrence is multiplied as in the polynomial
    coefficient decomposition, which returns J_l * prod_{i<=l} beta_i.
    """
    x = np.asarray(x, dtype=np.float64)
    J = np.zeros((order + 1, x.size))
    J[0] = 1.0
    beta = np.ones(order) if beta is None else np.asarray(beta, dtype=np.float64)
    if order >= 1:
        J[1] = beta[0] * ((a - b) / 2.0 + (a + b + 2.0) * x / 2.0)
    for l in range(2, order + 1):
        c = 2 * l + a + b
        mu = c * (c - 1) / (2 * l * (l + a + b))
        mu1 = (c - 1) * (a * a - b * b) / (2 * l * (l + a + b) * (c - 2))
        mu2 = (l + a - 1) * (l + b - 1) * c / (l * (l + a + b) * (c - 2))
        J[l] = beta[l - 1] * (mu * x + mu1) * J[l - 1] - beta[l - 1] * beta[l - 2] * mu2 * J[l - 2]
    norms = np.array([jacobi_norm(l, a, b) for l in range(order + 1)])
    return J / norms[:, None]


def jacobi_norm(l, a, b):
    """L2 norm of J_l^{a,b} on [-1, 1] for the weight (1-x)^a (1+x)^b."""
    lg = math.lgamma
    if l == 0:
        log_n2 = (a + b + 1) * math.log(2) + lg(a + 1) + lg(b + 1) - lg(a + b + 2)
    else:
        log_n2 = (
            (a + b + 1) * math.log(2)
            + lg(l + a + 1)
            + lg(l + b + 1)
            - math.log(2 * l + a + b + 1)
            - lg(l + a + b + 1)
            - lg(l + 1)
        )
    return math.exp(0.5 * log_n2)


def pcd_coefficients(alpha, beta_prime, gamma):
    """Jacobi coefficients from the polynomial coefficient decomposition.

    w_sl = alpha_sl * prod_{i<=l} beta_i, beta_i = beta_prime * tanh(gamma_i);
    alpha (S, L+1), gamma (L,). Returns w (S, L+1).
    """
    alpha = np.asarray(alpha, dtype=np.float64)
    beta = beta_prime * np.tanh(np.asarray(gamma, dtype=np.float64))
    prods = np.concatenate([[1.0], np.cumprod(beta)])
    return alpha * prods[None, :]


# ----------------------------------------------------------------------------- stages
@dataclasses.dataclass
class Stage:
    """One refinement stage: a filter bank run at a list of spectral sizes.

    family : one of FAMILIES. params : the family's parameters (validated).
    sizes : spectral sizes, run in order. iterations : iterations per size.
    """

    family: str
    params: dict
    sizes: list
    iterations: int = 1

    def bank(self, lam, lam_max):
        """Filter values (S, k) at eigenvalues ``lam`` (one shape), given its lam_max."""
        return FAMILIES[self.family].bank(self.params, np.asarray(lam, dtype=np.float64), lam_max)

    def lam_max(self, evals_a, evals_b, k):
        """(lam_max for a, lam_max for b) at spectral size k."""
        mode = self.params.get("lambda_max", "own")
        if mode == "own":
            return evals_a[k - 1], evals_b[k - 1]
        if mode == "mean":
            m = 0.5 * (evals_a[k - 1] + evals_b[k - 1])
            return m, m
        return float(mode), float(mode)


@dataclasses.dataclass
class Schedule:
    """A refinement schedule: name, description, the eigenpairs it needs, its stages."""

    name: str
    description: str
    stages: list
    init: dict = dataclasses.field(default_factory=dict)

    @property
    def k_max(self):
        return max(max(s.sizes) for s in self.stages) if self.stages else 0

    def steps(self):
        """Yield (stage, size) for every iteration, in order."""
        for st in self.stages:
            for size in st.sizes:
                for _ in range(st.iterations):
                    yield st, size


# ----------------------------------------------------------------------------- validation
def _err(path, msg):
    return FilterBankError(f"{path}: {msg}")


def _number(v, path, positive=False, nonneg=False):
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise _err(path, f"expected a finite number, got {json.dumps(v)[:40]}")
    if positive and v <= 0:
        raise _err(path, f"expected a positive number, got {v}")
    if nonneg and v < 0:
        raise _err(path, f"expected a non-negative number, got {v}")
    return float(v)


MAX_SIZE = 10000  # largest spectral size a schedule may name (sizes above k are clipped to k)


def _integer(v, path, minimum=None, maximum=None):
    if isinstance(v, bool) or not isinstance(v, int):
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        else:
            raise _err(path, f"expected an integer, got {json.dumps(v)[:40]}")
    if minimum is not None and v < minimum:
        raise _err(path, f"expected an integer >= {minimum}, got {v}")
    if maximum is not None and v > maximum:
        raise _err(path, f"expected an integer <= {maximum}, got {v}")
    return v


def _matrix(v, path, rows=None, cols=None):
    what = (
        f"{rows} rows of {cols} numbers"
        if rows is not None
        else f"rows of {cols} numbers"
        if cols is not None
        else "a list of rows of numbers"
    )
    if not isinstance(v, list) or not v or not all(isinstance(r, list) for r in v):
        raise _err(path, f"expected {what}")
    if rows is not None and len(v) != rows:
        raise _err(path, f"expected {what}, got {len(v)} rows")
    for i, r in enumerate(v):
        if cols is not None and len(r) != cols:
            raise _err(f"{path}[{i}]", f"expected {cols} numbers, got {len(r)}")
        for j, x in enumerate(r):
            _number(x, f"{path}[{i}][{j}]")
    n = len(v[0])
    if any(len(r) != n for r in v):
        raise _err(path, "rows have different lengths")
    return [[float(x) for x in r] for r in v]


def _vector(v, path, length=None):
    if not isinstance(v, list) or not v:
        raise _err(path, "expected a non-empty list of numbers")
    if length is not None and len(v) != length:
        raise _err(path, f"expected {length} numbers, got {len(v)}")
    return [_number(x, f"{path}[{i}]") for i, x in enumerate(v)]


def _sizes(v, path):
    if isinstance(v, dict):
        _keys(v, path, {"start", "stop", "step"}, {"start", "stop"})
        start = _integer(v["start"], f"{path}.start", 2, MAX_SIZE)
        stop = _integer(v["stop"], f"{path}.stop", 2, MAX_SIZE)
        step = _integer(v.get("step", 1), f"{path}.step", 1)
        if stop < start:
            raise _err(path, f"stop ({stop}) is below start ({start})")
        sizes = list(range(start, stop + 1, step))
        if sizes[-1] != stop:
            sizes.append(stop)
        return sizes
    if isinstance(v, list):
        if not v:
            raise _err(path, "expected at least one spectral size")
        return [_integer(x, f"{path}[{i}]", 2, MAX_SIZE) for i, x in enumerate(v)]
    return [_integer(v, path, 2, MAX_SIZE)]


def _keys(d, path, allowed, required=()):
    if not isinstance(d, dict):
        raise _err(path, f"expected an object, got {type(d).__name__}")
    for key in required:
        if key not in d:
            raise _err(f"{path}.{key}" if path else key, "missing")
    for key in d:
        if key not in allowed:
            where = f"{path}.{key}" if path else key
            raise _err(where, f"unknown key (expected one of {', '.join(sorted(allowed))})")


INIT_KEYS = {
    "k",
    "descriptor_step",
    "weights",
    "orientation",
    "candidates",
    "directions",
    "refined",
    "scored",
    "turned",
    "recombine",
    "sparse",
}
DIRECTIONS = ("auto", "both", "forward")
WEIGHT_KEYS = {"descriptor", "laplacian", "commutativity", "orientation"}


def parse_init(d, path="init"):
    """Validate the ``init`` block of a schedule (initial-map parameters)."""
    _keys(d, path, INIT_KEYS)
    out = {}
    if "k" in d:
        out["k"] = _integer(d["k"], f"{path}.k", 2)
    if "descriptor_step" in d:
        out["descriptor_step"] = _integer(d["descriptor_step"], f"{path}.descriptor_step", 1)
    if "orientation" in d:
        out["orientation"] = _number(d["orientation"], f"{path}.orientation")
    if "weights" in d:
        _keys(d["weights"], f"{path}.weights", WEIGHT_KEYS)
        out["weights"] = {k: _number(v, f"{path}.weights.{k}", nonneg=True) for k, v in d["weights"].items()}
    if "directions" in d:
        if d["directions"] not in DIRECTIONS:
            raise _err(
                f"{path}.directions",
                f"expected one of {', '.join(DIRECTIONS)}, got {json.dumps(d['directions'])[:40]}",
            )
        out["directions"] = d["directions"]
    if "refined" in d:
        out["refined"] = _integer(d["refined"], f"{path}.refined", 1)
    for key in ("scored", "turned", "recombine", "sparse"):
        if key in d:
            if not isinstance(d[key], bool):
                raise _err(f"{path}.{key}", f"expected true or false, got {json.dumps(d[key])[:40]}")
            out[key] = d[key]
    if "candidates" in d:
        c = d["candidates"]
        if not isinstance(c, list):
            raise _err(f"{path}.candidates", "expected a list of {k, orientation} objects (empty: no search)")
        out["candidates"] = []
        for i, cand in enumerate(c):
            where = f"{path}.candidates[{i}]"
            _keys(cand, where, {"k", "orientation"}, {"k"})
            out["candidates"].append(
                {
                    "k": _integer(cand["k"], f"{where}.k", 2),
                    "orientation": (
                        _number(cand["orientation"], f"{where}.orientation")
                        if "orientation" in cand
                        else None
                    ),
                }
            )
    return out


# ----------------------------------------------------------------------------- families
class Family:
    """A filter family: the keys of its stages, their validation and its bank.

    Adding a family is one subclass here and one entry in :data:`FAMILIES`.
    ``keys``: the family's own stage keys; ``required``: those that must be given.
    """

    name = ""
    keys = frozenset()
    required = frozenset()

    def parse(self, d, path):
        """The family's validated parameters from stage object ``d`` (JSON path ``path``)."""
        return {}

    def bank(self, params, lam, lam_max):
        """Filter values (S, k) at eigenvalues ``lam`` of one shape with largest eigenvalue lam_max."""
        raise NotImplementedError


class ZoomOut(Family):
    """The ideal filter h = 1 on the stage's spectral size (ZoomOut)."""

    name = "zoomout"

    def bank(self, params, lam, lam_max):
        return np.ones((1, lam.size))


class Heat(Family):
    """Heat kernels exp(-t lam); times absolute on unit-area shapes, or relative to lam_max."""

    name = "heat"
    keys = frozenset({"times", "relative"})
    required = frozenset({"times"})

    def parse(self, d, path):
        times = _vector(d["times"], f"{path}.times")
        for i, t in enumerate(times):
            _number(t, f"{path}.times[{i}]", nonneg=True)
        rel = d.get("relative", False)
        if not isinstance(rel, bool):
            raise _err(f"{path}.relative", "expected true or false")
        return {"times": times, "relative": rel}

    def bank(self, params, lam, lam_max):
        times = np.asarray(params["times"], dtype=np.float64)
        if params.get("relative", False):
            times = times / lam_max
        return heat(lam, times)


class Meyer(Family):
    """The tight-frame Meyer bank of wavelet preservation (sum h^2 = 1 on [0, lam_max])."""

    name = "meyer"
    keys = frozenset({"filters"})
    required = frozenset({"filters"})

    def parse(self, d, path):
        return {"filters": _integer(d["filters"], f"{path}.filters", 2)}

    def bank(self, params, lam, lam_max):
        return meyer(lam, params["filters"], lam_max)


class Laplacian(Family):
    """h(lam) = lam + shift * lam_max: commutativity with the Laplacian."""

    name = "laplacian"
    keys = frozenset({"shift"})

    def parse(self, d, path):
        return {"shift": _number(d.get("shift", 1e-2), f"{path}.shift", positive=True)}

    def bank(self, params, lam, lam_max):
        return (lam + params.get("shift", 1e-2) * lam_max)[None, :]


class Jacobi(Family):
    """h_s(x) = sum_l w_sl J_l^{a,b}(x), x = 2 lam / lam_max - 1, orthonormal Jacobi basis;
    w given directly (``coefficients``) or by the polynomial coefficient decomposition (``pcd``)."""

    name = "jacobi"
    keys = frozenset({"a", "b", "order", "filters", "coefficients", "pcd"})
    required = frozenset({"order"})

    def parse(self, d, path):
        order = _integer(d["order"], f"{path}.order", 0)
        a = _number(d.get("a", 0.0), f"{path}.a")
        b = _number(d.get("b", 0.0), f"{path}.b")
        if a <= -1 or b <= -1:
            raise _err(path, f"Jacobi parameters need a > -1 and b > -1, got a={a}, b={b}")
        if ("coefficients" in d) == ("pcd" in d):
            raise _err(path, "give exactly one of 'coefficients' or 'pcd'")
        rows = _integer(d["filters"], f"{path}.filters", 1) if "filters" in d else None
        if "coefficients" in d:
            w = _matrix(d["coefficients"], f"{path}.coefficients", rows=rows, cols=order + 1)
        else:
            pcd = d["pcd"]
            _keys(pcd, f"{path}.pcd", {"alpha", "beta_prime", "gamma"}, {"alpha", "beta_prime", "gamma"})
            alpha = _matrix(pcd["alpha"], f"{path}.pcd.alpha", rows=rows, cols=order + 1)
            bp = _number(pcd["beta_prime"], f"{path}.pcd.beta_prime")
            gamma = _vector(pcd["gamma"], f"{path}.pcd.gamma", length=order) if order else []
            w = pcd_coefficients(alpha, bp, gamma).tolist()
        return {"a": a, "b": b, "order": order, "coefficients": w}

    def bank(self, params, lam, lam_max):
        x = np.clip(2.0 * lam / lam_max - 1.0, -1.0, 1.0)
        basis = jacobi_basis(x, params["a"], params["b"], params["order"])
        return np.asarray(params["coefficients"]) @ basis


FAMILIES = {f.name: f for f in (Heat(), Meyer(), ZoomOut(), Jacobi(), Laplacian())}
STAGE_KEYS = frozenset({"family", "sizes", "k", "iterations", "lambda_max", "bidirectional", "comment"})


def parse_stage(d, path):
    """Validate one stage object; returns a :class:`Stage`."""
    if not isinstance(d, dict):
        raise _err(path, f"expected an object, got {type(d).__name__}")
    names = ", ".join(FAMILIES)
    if "family" not in d:
        raise _err(f"{path}.family", f"missing (one of {names})")
    fam = d["family"]
    if not isinstance(fam, str) or fam not in FAMILIES:
        raise _err(f"{path}.family", f"unknown family {json.dumps(fam)[:30]} (expected one of {names})")
    family = FAMILIES[fam]
    _keys(d, path, STAGE_KEYS | family.keys, family.required)
    if "sizes" in d and "k" in d:
        raise _err(path, "give either 'sizes' or 'k', not both")
    if "sizes" not in d and "k" not in d:
        raise _err(f"{path}.sizes", "missing (a spectral size, a list, or {start, stop, step})")
    sizes = _sizes(d.get("sizes", d.get("k")), f"{path}.{'sizes' if 'sizes' in d else 'k'}")
    iters = _integer(d.get("iterations", 1), f"{path}.iterations", 1)
    params = {}
    lm = d.get("lambda_max", "own")
    if lm not in ("own", "mean"):
        lm = _number(lm, f"{path}.lambda_max", positive=True)
    params["lambda_max"] = lm
    bidir = d.get("bidirectional", False)
    if not isinstance(bidir, bool):
        raise _err(f"{path}.bidirectional", "expected true or false")
    params["bidirectional"] = bidir
    params.update(family.parse(d, path))
    return Stage(family=fam, params=params, sizes=sizes, iterations=iters)


def parse_schedule(d, name="schedule"):
    """Validate a schedule object (as loaded from JSON); returns a :class:`Schedule`."""
    _keys(d, "", {"name", "description", "stages", "init", "comment", "fit"}, {"stages"})
    if "fit" in d and not isinstance(d["fit"], dict):
        raise _err(
            "fit", f"expected an object (what sfop fit fitted the schedule on), got {type(d['fit']).__name__}"
        )
    stages = d["stages"]
    if not isinstance(stages, list) or not stages:
        raise _err("stages", "expected a non-empty list of stages")
    parsed = [parse_stage(s, f"stages[{i}]") for i, s in enumerate(stages)]
    init = parse_init(d.get("init", {}))
    nm = d.get("name", name)
    desc = d.get("description", "")
    if not isinstance(nm, str) or not isinstance(desc, str):
        raise _err("name" if not isinstance(nm, str) else "description", "expected a string")
    return Schedule(name=nm, description=desc, stages=parsed, init=dict(init))


def load_schedule(path):
    """Read and validate a schedule JSON file. Errors name the file and the JSON path."""
    path = os.fspath(path)
    try:
        with open(path) as fh:
            text = fh.read()
    except OSError as exc:
        raise FilterBankError(f"{path}: cannot read filter-bank file ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise FilterBankError(f"{path}: not a text file") from None
    try:
        d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FilterBankError(f"{path}, line {exc.lineno}: invalid JSON ({exc.msg})") from None
    try:
        return parse_schedule(d, name=os.path.splitext(os.path.basename(path))[0])
    except FilterBankError as exc:
        raise FilterBankError(f"{path}: {exc}") from None


# ----------------------------------------------------------------------------- presets
def preset_names():
    """Names of the presets shipped with sfop, sorted."""
    files = resources.files("sfop").joinpath("presets").iterdir()
    return sorted(f.name[:-5] for f in files if f.name.endswith(".json"))


def load_preset(name):
    """Load a shipped preset by name (``sfop presets`` lists them)."""
    names = preset_names()
    if name not in names:
        raise FilterBankError(f"unknown preset {name!r} (available: {', '.join(names)})")
    text = resources.files("sfop").joinpath("presets", name + ".json").read_text()
    return parse_schedule(json.loads(text), name=name)


def get_schedule(filters):
    """A :class:`Schedule` from a Schedule, a dict, a preset name or a JSON path."""
    if isinstance(filters, Schedule):
        return filters
    if isinstance(filters, dict):
        return parse_schedule(filters)
    if isinstance(filters, (str, os.PathLike)):
        s = os.fspath(filters)
        if s.endswith(".json") or os.sep in s:
            return load_schedule(s)
        return load_preset(s)
    raise FilterBankError(
        f"filters must be a preset name, a JSON path or a dict, got {type(filters).__name__}"
    )
