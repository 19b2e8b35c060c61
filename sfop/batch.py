"""Batch matching: many pairs, several processes, resumable, with a summary.

A pair list comes from a text/CSV file (``source target [name]`` per line,
whitespace or comma separated, ``#`` comments; relative paths are relative to
the file's folder), from all pairs of a list of meshes, or from a template
against a list of meshes. Each pair's map is written atomically to
``OUT/<name>.txt``; a pair whose output exists is skipped, so a killed run
resumes where it stopped. Every finished pair appends one JSON line to
``OUT/summary.jsonl``: pair, source, target, status, seconds, output, and
``error`` (the message) for a failed pair or ``geodesic_error`` (x100) when
ground truth is given.
"""
import dataclasses
import itertools
import json
import os
import time

from .errors import InputError

SUMMARY = "summary.jsonl"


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
    return pairs[i - 1::n]


def check_names(pairs):
    seen = {}
    for p in pairs:
        if p.name in seen:
            raise InputError(f"two pairs write the same output '{p.name}.txt': "
                             f"{seen[p.name].source} -> {seen[p.name].target} and {p.source} -> {p.target}")
        seen[p.name] = p


_WORKER = {}


def _init_worker(options):
    _WORKER.clear()
    _WORKER.update(options)
    _WORKER["shapes"] = {}
    _WORKER["geodesics"] = {}


def _prepared(path):
    from .pipeline import prepare
    shapes = _WORKER["shapes"]
    if path not in shapes:
        if len(shapes) >= 32:
            shapes.pop(next(iter(shapes)))
        shapes[path] = prepare(path, k=_WORKER["k"], cache_dir=_WORKER["cache_dir"],
                               laplacian=_WORKER["laplacian"])
    return shapes[path]


def read_vts(path):
    """A ``.vts`` ground-truth file (one 1-based vertex index per line) as 0-based indices."""
    from .io import read_index_table
    if not os.path.exists(path):
        raise InputError(f"{path}: no ground-truth file")
    g = read_index_table(path, "ground truth", max_columns=1)[0][:, 0]
    if g.min() < 1:
        raise InputError(f"{path}: expected 1-based vertex indices, found {g.min()}")
    return g - 1


def _pair_error(pair, p2p):
    """Mean geodesic error (x100, sqrt-area) of a pair's map from STEM.vts files in gt_dir."""
    from .evaluate import HeatGeodesics, geodesic_error
    gt = _WORKER["gt_dir"]
    ia = read_vts(os.path.join(gt, _stem(pair.source) + ".vts"))
    ib = read_vts(os.path.join(gt, _stem(pair.target) + ".vts"))
    cache = _WORKER["geodesics"]
    geo = cache.get(pair.target)
    if geo is None:
        target = _prepared(pair.target)
        if target.repair.changed:
            raise InputError(f"{pair.target}: ground-truth error needs a mesh without repairs")
        # the unit-area working mesh: the sqrt-area error does not depend on the scale
        geo = HeatGeodesics(target.spectrum.vertices, target.spectrum.faces)
        if len(cache) >= 8:
            cache.pop(next(iter(cache)))
        cache[pair.target] = geo
    return round(100 * geodesic_error(p2p, geo.V, geo.F, ia, ib, geo=geo).mean, 4)


def _run_pair(pair):
    from .io import write_map
    from .pipeline import match
    t = time.perf_counter()
    out = os.path.join(_WORKER["out"], pair.name + ".txt")
    try:
        res = match(_prepared(pair.source), _prepared(pair.target), filters=_WORKER["schedule"])
        write_map(out, res.p2p, one_based=_WORKER["one_based"])
        rec = {"pair": pair.name, "source": pair.source, "target": pair.target, "status": "ok",
               "seconds": round(time.perf_counter() - t, 3), "output": out}
        if _WORKER.get("gt_dir"):
            try:
                rec["geodesic_error"] = _pair_error(pair, res.p2p)
            except InputError as exc:
                rec["geodesic_error"] = None
                rec["geodesic_error_note"] = str(exc)
        return rec
    except InputError as exc:
        return {"pair": pair.name, "source": pair.source, "target": pair.target, "status": "failed",
                "seconds": round(time.perf_counter() - t, 3), "error": str(exc)}
    except Exception as exc:  # a crash on one pair must not stop the batch
        return {"pair": pair.name, "source": pair.source, "target": pair.target, "status": "failed",
                "seconds": round(time.perf_counter() - t, 3), "error": f"{type(exc).__name__}: {exc}"}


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
        futures = [client.submit(_run_pair_with, options, p, pure=False, key=f"sfop-{options['token']}-{i}")
                   for i, p in enumerate(todo)]
        for fut in as_completed(futures):
            yield fut.result()
    finally:
        client.close()


def run_batch(pairs, out_dir, schedule, k=None, cache_dir=None, jobs=1, one_based=False,
              progress=None, laplacian="auto", gt_dir=None, force=False, scheduler=None):
    """Match every pair whose output is missing (every pair with ``force``).

    ``gt_dir``: folder of ``STEM.vts`` ground-truth files (FAUST/TOSCA layout,
    1-based); each record then holds the pair's mean geodesic error (x100).
    ``progress(done, total, failures, eta_seconds)`` is called after each pair.
    ``scheduler``: address of a Dask distributed scheduler (``tcp://host:8786``)
    to run the pairs on instead of local processes; the output and cache
    folders must then be shared with the workers.
    Returns ``(records, skipped)``: the summary records of this run, and how
    many pairs were skipped because their map exists.
    """
    from .filters import get_schedule
    schedule = get_schedule(schedule)
    check_names(pairs)
    os.makedirs(out_dir, exist_ok=True)
    todo = [p for p in pairs if force or not os.path.exists(os.path.join(out_dir, p.name + ".txt"))]
    skipped = len(pairs) - len(todo)
    todo.sort(key=lambda p: (p.source, p.target))  # neighbours share prepared shapes
    options = {"out": out_dir, "schedule": schedule, "k": k, "cache_dir": cache_dir,
               "one_based": one_based, "laplacian": laplacian, "gt_dir": gt_dir}
    records, failures, t0 = [], 0, time.perf_counter()
    summary = os.path.join(out_dir, SUMMARY)
    options["token"] = f"{os.getpid()}-{time.time_ns()}"
    if scheduler:
        results = _dask_results(scheduler, options, todo)
        pool = None
    elif jobs <= 1:
        _init_worker(options)
        results = map(_run_pair, todo)
        pool = None
    else:
        import multiprocessing
        pool = multiprocessing.get_context("spawn").Pool(jobs, initializer=_init_worker, initargs=(options,))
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
    return records, skipped
