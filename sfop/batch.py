"""Batch matching: many pairs, several processes, resumable, with a summary.

A pair list comes from a text/CSV file (``source target [name]`` per line,
whitespace or comma separated, ``#`` comments; relative paths are relative to
the file's folder), from all pairs of a list of meshes, or from a template
against a list of meshes. Each pair's map is written atomically to
``OUT/<name>.txt``; a pair whose output exists is skipped, so a killed run
resumes where it stopped. Every finished pair appends one JSON line to
``OUT/summary.jsonl``: pair, source, target, status, seconds, output, and
``error`` (the message) for a failed pair; for a matched one ``unsure`` (the
reasons the map may be wrong, see :meth:`sfop.ranking.Ranking.doubts`; empty when none),
``confidence`` (:class:`sfop.ranking.Confidence`: value, level and the scores behind it),
the chosen map's ``dirichlet`` and ``coverage`` scores (:mod:`sfop.score`), and
``geodesic_error`` (x100) when ground truth is given, ``landmarks`` (how many the pair was
matched with, from ``--landmarks-dir``), and ``blas_threads`` (the BLAS threads the pair
ran with: with ``--jobs N``, each worker gets 1/N of those the batch may use).

Messages: a worker process logs like the process that started the batch (the
``sfop`` logger's level; a spawned worker writes ``sfop: ...`` lines to stderr), a
pair's unsure lines are left to the summary (the command prints them after the
batch, each with its pair's name), and a warning is said once per process, not once
per pair (:class:`BatchLog`).
"""

import contextlib
import dataclasses
import itertools
import json
import logging
import multiprocessing
import os
import sys
import time

import numpy as np
from threadpoolctl import threadpool_limits

from .collection import check_collection, checkable
from .errors import InputError
from .evaluate import Geodesics, geodesic_error
from .io import read_ground_truth, read_map, write_map
from .landmarks import pair_landmarks, read_landmark_dir
from .options import MatchOptions
from .parallel import blas_threads
from .pipeline import match, spectral_sizes
from .shape import load_surface, prepare_arrays

SUMMARY = "summary.jsonl"
log = logging.getLogger("sfop")


class BatchLog(logging.Filter):
    """The ``sfop`` logger's filter while a batch runs: a pair's unsure lines
    (:func:`sfop.match` marks them ``sfop_unsure``) are left to the batch's summary,
    and a warning already said in this process is not said again (one line for
    every pair's "sizes above k are clipped")."""

    def __init__(self):
        super().__init__()
        self.said = set()

    def filter(self, record):
        if getattr(record, "sfop_unsure", False):
            return False
        if record.levelno < logging.WARNING:
            return True
        msg = record.getMessage()
        if msg in self.said:
            return False
        if len(self.said) >= 1000:  # a long batch's memory stays bounded
            self.said.clear()
        self.said.add(msg)
        return True


@contextlib.contextmanager
def batch_log():
    """:class:`BatchLog` on the ``sfop`` logger of this process while many pairs are matched
    (a batch, the pairs of ``sfop fit``)."""
    f = BatchLog()
    log.addFilter(f)
    try:
        yield
    finally:
        log.removeFilter(f)


def _worker_log(level):
    """In a worker process: the ``sfop`` logger at the batch's ``level``, writing
    ``sfop: ...`` to stderr where nothing else is set up (a spawned process), filtered
    by :class:`BatchLog`."""
    if not log.handlers and not logging.getLogger().handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(logging.Formatter("sfop: %(message)s"))
        log.addHandler(handler)
    log.setLevel(level)
    if not any(isinstance(f, BatchLog) for f in log.filters):
        log.addFilter(BatchLog())


@dataclasses.dataclass
class Pair:
    source: str
    target: str
    name: str


def _stem(path):
    return os.path.splitext(os.path.basename(path))[0]


def _pair(src, tgt, name=None):
    return Pair(src, tgt, name or f"{_stem(src)}__{_stem(tgt)}")


def read_pairs(path):
    """Pairs from a text or CSV file; errors name the file and line."""
    path = os.fspath(path)
    base = os.path.dirname(os.path.abspath(path))
    try:
        with open(path) as fh:
            lines = fh.readlines()
    except OSError as exc:
        raise InputError(f"{path}: cannot read pair list ({exc.strerror})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file") from None
    pairs = []
    for no, line in enumerate(lines, start=1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        parts = [p.strip() for p in (line.split(",") if "," in line else line.split())]
        parts = [p for p in parts if p]
        if len(parts) not in (2, 3):
            raise InputError(f"{path}, line {no}: expected 'source target [name]', got {len(parts)} fields")
        if no == 1 and parts[:2] == ["source", "target"]:
            continue  # CSV header
        src, tgt = (p if os.path.isabs(p) else os.path.join(base, p) for p in parts[:2])
        pairs.append(_pair(src, tgt, parts[2] if len(parts) == 3 else None))
    if not pairs:
        raise InputError(f"{path}: no pairs")
    return pairs


def all_pairs(meshes):
    """Every unordered pair (i < j) of ``meshes``, matched i -> j."""
    return [_pair(a, b) for a, b in itertools.combinations(meshes, 2)]


def template_pairs(template, meshes):
    """Each mesh matched to the template (mesh -> template)."""
    return [_pair(m, template) for m in meshes if os.path.abspath(m) != os.path.abspath(template)]


def shard(pairs, spec):
    """Keep the I-th of N interleaved parts; ``spec`` is "I/N" with 1 <= I <= N."""
    try:
        i, n = (int(x) for x in spec.split("/"))
    except ValueError:
        raise InputError(f"--shard: expected I/N (e.g. 2/8), got {spec!r}") from None
    if n < 1 or not 1 <= i <= n:
        raise InputError(f"--shard: need 1 <= I <= N, got {spec!r}")
    return pairs[i - 1 :: n]


def check_names(pairs):
    seen = {}
    for p in pairs:
        if p.name in seen:
            raise InputError(
                f"two pairs write the same output '{p.name}.txt': "
                f"{seen[p.name].source} -> {seen[p.name].target} and {p.source} -> {p.target}"
            )
        seen[p.name] = p


_WORKER = {}


def _init_worker(options):
    _WORKER.clear()
    _WORKER.update(options)
    _WORKER["shapes"] = {}
    _WORKER["geodesics"] = {}
    if options.get("log_level") is not None:
        _worker_log(options["log_level"])
    if options.get("blas_threads"):
        # a pool's workers share the cores: workers x threads <= the cores allowed
        _WORKER["limit"] = threadpool_limits(limits=options["blas_threads"], user_api="blas")


def _prepared(paths, keep=32):
    """The prepared shapes of ``paths``, memoised per worker (the ``keep`` most recently
    used, never evicting one of ``paths``; None: all); every mesh not yet prepared is read
    and checked before any spectrum is computed."""

    shapes = _WORKER["shapes"]
    wanted = dict.fromkeys(paths)
    for p in wanted:
        if p in shapes:
            shapes[p] = shapes.pop(p)  # the least recently used go first
    meshes = {p: load_surface(p) for p in wanted if p not in shapes}
    opts, (k_default, k_min) = _WORKER["options"], _WORKER["sizes"]
    for path, mesh in meshes.items():
        old = [p for p in shapes if p not in wanted]
        if keep is not None and len(shapes) >= keep and old:
            # never one of this call's own shapes: the pair needs it
            shapes.pop(old[0])
        shapes[path] = prepare_arrays(
            mesh,
            k=opts.k,
            k_default=k_default,
            k_min=k_min,
            cache_dir=_WORKER["cache_dir"],
            laplacian=opts.laplacian,
        )
    return [shapes[p] for p in paths]


def _pair_error(pair, p2p, target):
    """Mean geodesic error (x100, sqrt-area) of a pair's map from STEM.vts files in gt_dir."""

    gt = _WORKER["gt_dir"]
    ia = read_ground_truth(os.path.join(gt, _stem(pair.source) + ".vts"))[:, 0]
    ib = read_ground_truth(os.path.join(gt, _stem(pair.target) + ".vts"))[:, 0]
    cache = _WORKER["geodesics"]
    geo = cache.get(pair.target)
    if geo is None:
        rep = target.repair
        if rep.changed and not np.array_equal(rep.original, np.arange(rep.n_input)):
            # a repair that only dropped faces (duplicated, degenerate) keeps the indices
            raise InputError(f"{pair.target}: ground-truth error needs a mesh whose vertices were kept")
        # the unit-area working mesh: the sqrt-area error does not depend on the scale
        geo = Geodesics(target.spectrum.vertices, target.spectrum.faces)
        if len(cache) >= 8:
            cache.pop(next(iter(cache)))
        cache[pair.target] = geo
    return round(100 * geodesic_error(p2p, geo.V, geo.F, ia, ib, geo=geo).mean, 4)


def _base(pair):
    """The fields of every summary record of a pair."""
    return {"pair": pair.name, "source": pair.source, "target": pair.target}


def _add_error(rec, pair, p2p, target):
    """With ground truth (``gt_dir``), the map's geodesic error in ``rec`` (or why none)."""
    if _WORKER.get("gt_dir"):
        try:
            rec["geodesic_error"] = _pair_error(pair, p2p, target)
        except InputError as exc:
            rec["geodesic_error"], rec["geodesic_error_note"] = None, str(exc)


def _landmarks(pair, source, target):
    """The pair's :class:`sfop.landmarks.Landmarks` from the landmark folder (None when
    either shape has no file); a vertex out of range names its file and line."""
    lists = _WORKER.get("landmarks") or {}
    la, lb = lists.get(_stem(pair.source)), lists.get(_stem(pair.target))
    if la is None or lb is None:
        return None
    return pair_landmarks(la, lb, source.n_input, target.n_input)


def _run_pair(pair):

    t = time.perf_counter()
    out = os.path.join(_WORKER["out"], pair.name + ".txt")
    base = _base(pair)
    try:
        source, target = _prepared([pair.source, pair.target])
        landmarks = _landmarks(pair, source, target)
        res = match(source, target, options=_WORKER["options"], landmarks=landmarks)
        write_map(out, res.p2p, one_based=_WORKER["one_based"])
        rec = dict(base, status="ok", seconds=round(time.perf_counter() - t, 3), output=out)
        rec["landmarks"] = 0 if landmarks is None else len(landmarks)
        rec["blas_threads"] = blas_threads()
        if res.winner is not None:
            rec.update(
                dirichlet=round(res.winner.quality.dirichlet, 4),
                coverage=round(res.winner.quality.coverage, 4),
            )
        rec["unsure"] = list(res.unsure)
        rec["confidence"] = None if res.confidence is None else res.confidence.report()
        _add_error(rec, pair, res.p2p, target)
        return rec
    except InputError as exc:
        error = str(exc)
    except Exception as exc:  # noqa: BLE001 - a crash on one pair must not stop the batch
        error = f"{type(exc).__name__}: {exc}"
    return dict(base, status="failed", seconds=round(time.perf_counter() - t, 3), error=error)


def _run_pair_with(options, pair):
    """One pair on a Dask worker: (re)initialise the worker state for these options."""
    if _WORKER.get("token") != options["token"]:
        _init_worker(options)
    return _run_pair(pair)


def _dask_results(address, options, todo):
    """Run the pairs on a Dask distributed cluster; yield records as they finish."""
    try:
        from distributed import Client, as_completed
    except ImportError:
        raise InputError("--scheduler needs Dask distributed: pip install 'sfop[dask]'") from None
    try:
        client = Client(address, timeout=10)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError(f"--scheduler {address}: cannot connect ({str(exc)[:100]})") from None
    try:
        futures = [
            client.submit(_run_pair_with, options, p, pure=False, key=f"sfop-{options['token']}-{i}")
            for i, p in enumerate(todo)
        ]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.close()


def run_batch(
    pairs,
    out_dir,
    options=None,
    cache_dir=None,
    jobs=1,
    one_based=False,
    progress=None,
    gt_dir=None,
    force=False,
    scheduler=None,
    consistent=False,
    landmarks_dir=None,
    check=True,
):
    """Match every pair whose output is missing (every pair with ``force``).

    ``options``: a :class:`sfop.options.MatchOptions` (schedule, k, samples,
    Laplacian, flip correction, init overrides), the same for every pair.

    ``gt_dir``: folder of ``STEM.vts`` ground-truth files (FAUST/TOSCA layout,
    1-based); each record then holds the pair's mean geodesic error (x100).
    ``progress(done, total, failures, eta_seconds)`` is called after each pair.
    ``scheduler``: address of a Dask distributed scheduler (``tcp://host:8786``)
    to run the pairs on instead of local processes; the output and cache
    folders must then be shared with the workers.
    ``check``: after the pairwise maps, check them against each other
    (:func:`sfop.collection.check_collection`, on this machine, over every pair whose map
    exists, earlier runs' included, when their shapes form a collection that can:
    :func:`sfop.collection.checkable`); each map that disagrees with the rest is a
    summary record with status ``doubted`` (the shape it disagreed at, the reason,
    ``unsure``: the line to report, and ``confidence``: level "low", ``by``
    "collection"). Shapes the collection could not decide on get one with status
    ``undecided``.
    ``consistent``: check (whatever ``check`` says) and replace the maps that disagree;
    each replacement is a summary record with status ``replaced`` (the shape it
    disagreed at, the shape it was re-derived through, the scores before and after, the
    reason; ``geodesic_error`` again with ``gt_dir``); a map that disagrees but whose
    re-derived map scores worse is kept, with status ``kept``, and one with no trusted
    path to re-derive it is ``doubted``.
    ``landmarks_dir``: folder of ``STEM.txt`` landmark files, one vertex a line, row l of
    every file the same landmark (:func:`sfop.landmarks.read_landmark_dir`, read and checked
    before any pair: a bad file stops the batch); a pair whose two shapes have files is
    matched with them (``landmarks=`` of :func:`sfop.match`), its re-derived maps too.
    Returns ``(records, skipped)``: the summary records of this run, and how
    many pairs were skipped because their map exists.
    """

    options = options or MatchOptions()
    sizes = spectral_sizes(options.filters, options.init_settings)
    check_names(pairs)
    landmarks = None
    if landmarks_dir is not None:
        stems = [_stem(x) for p in pairs for x in (p.source, p.target)]
        landmarks = read_landmark_dir(landmarks_dir, stems, one_based=one_based)
    os.makedirs(out_dir, exist_ok=True)
    todo = [p for p in pairs if force or not os.path.exists(os.path.join(out_dir, p.name + ".txt"))]
    skipped = len(pairs) - len(todo)
    todo.sort(key=lambda p: (p.source, p.target))  # neighbours share prepared shapes
    token = f"{os.getpid()}-{time.time_ns()}"
    state = {
        "out": out_dir,
        "options": options,
        "sizes": sizes,
        "cache_dir": cache_dir,
        "one_based": one_based,
        "gt_dir": gt_dir,
        "landmarks": landmarks,
        "token": token,
    }
    with batch_log():
        records, failures, t0 = [], 0, time.perf_counter()
        summary = os.path.join(out_dir, SUMMARY)
        # a worker process logs at this process's level
        worker_state = dict(state, log_level=log.getEffectiveLevel())
        if scheduler:
            results = _dask_results(scheduler, worker_state, todo)
            pool = None
        elif jobs <= 1:
            _init_worker(state)
            results = map(_run_pair, todo)
            pool = None
        else:
            # each worker's BLAS gets its share of the threads this process may use (a worker
            # with the whole machine's fights the others: 2.8x slower on two cores)
            worker = dict(worker_state, blas_threads=max(1, blas_threads() // jobs))
            pool = multiprocessing.get_context("spawn").Pool(
                jobs, initializer=_init_worker, initargs=(worker,)
            )
            results = pool.imap_unordered(_run_pair, todo)
        try:
            with open(summary, "a") as fh:
                for i, rec in enumerate(results, start=1):
                    failures += rec["status"] != "ok"
                    fh.write(json.dumps(rec) + "\n")
                    fh.flush()
                    records.append(rec)
                    if progress:
                        el = time.perf_counter() - t0
                        progress(i + skipped, len(pairs), failures, el / i * (len(todo) - i))
        finally:
            if pool is not None:
                pool.terminate()
        if (consistent or check) and checkable([(p.source, p.target) for p in pairs]):
            if scheduler or jobs > 1:
                _init_worker(state)  # the check runs here, with this process's prepared shapes
            with open(summary, "a") as fh:
                for rec in _consistency(pairs, replace=consistent):
                    fh.write(json.dumps(rec) + "\n")
                    fh.flush()
                    records.append(rec)
        return records, skipped


def _consistency(pairs, replace=True):
    """Summary records of :func:`sfop.collection.check_collection` over the pairs whose
    map exists; with ``replace``, replaced maps are written over the old ones
    (atomically), else the maps that disagree are only reported (``doubted``)."""
    out_dir, one_based, opts = _WORKER["out"], _WORKER["one_based"], _WORKER["options"]
    done = [p for p in pairs if os.path.exists(os.path.join(out_dir, p.name + ".txt"))]
    paths = list(dict.fromkeys(x for p in done for x in (p.source, p.target)))
    try:
        shapes = dict(zip(paths, _prepared(paths, keep=None), strict=True))
    except InputError as exc:
        return [{"status": "undecided", "shape": None, "error": f"the collection check: {exc}"}]
    by_key = {(p.source, p.target): p for p in done}
    maps = {}
    for key, p in by_key.items():
        na, nb = shapes[key[0]].n_input, shapes[key[1]].n_input
        maps[key] = read_map(os.path.join(out_dir, p.name + ".txt"), na, nb, one_based=one_based)

    def refine(a, b, p2p):
        lm = _landmarks(by_key.get((a, b)) or _pair(a, b), shapes[a], shapes[b])
        return match(shapes[a], shapes[b], options=opts, p2p_init=p2p, landmarks=lm).p2p

    result = check_collection(shapes, maps, refine=refine, rederive=replace)
    records = []
    for r in result.replaced:
        pair = by_key[r.pair]
        out = os.path.join(out_dir, pair.name + ".txt")
        write_map(out, r.p2p, one_based=one_based)
        rec = {
            **_base(pair),
            "status": "replaced",
            "output": out,
            "shape": r.shape,
            "through": r.through,
            "score_before": round(r.before, 4),
            "score_after": round(r.after, 4),
            "reason": r.reason,
        }
        _add_error(rec, pair, r.p2p, shapes[pair.target])
        records.append(rec)
    for r in result.kept:
        pair = by_key[r.pair]
        records.append(dict(_base(pair), status="kept", reason=r.reason))
    for r in result.doubted:
        # not re-derived: a plain batch, or no trusted path to re-derive it through
        why = f"{r.reason}; no trusted path to re-derive it" if replace else r.reason
        line = f"the collection disagrees: {why} (score {r.score:.3f})"
        if not replace:
            line += "; --consistent re-derives it through the maps that agree"
        # the pair's confidence, once the collection has doubted it (the contest's is in
        # its "ok" record): low, as for any unsure map
        conf = {"value": 0.0, "level": "low", "score": round(r.score, 4), "by": "collection"}
        records.append(
            dict(
                _base(by_key[r.pair]),
                status="doubted",
                shape=r.shape,
                reason=why,
                unsure=[line],
                confidence=conf,
            )
        )
    for x in result.undecided:
        v = result.verdicts[x]
        records.append(
            {
                "status": "undecided",
                "shape": x,
                "clusters": v.clusters,
                "medians": [round(m, 4) for m in v.medians],
                "reason": "its maps fall into clusters that disagree, and the collection's "
                "scores do not say which is right (another shape or a few landmarks would)",
            }
        )
    return records
