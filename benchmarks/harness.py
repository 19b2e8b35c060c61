"""What every benchmark shares: the data, the error, the stamp and the results files.

- :data:`DATA`: the benchmark shapes, from ``$SFOP_DATA`` as for the tests, else
  ``../shared/data`` beside the project.
- :class:`Errors`: the mean geodesic error of a map (x100, sqrt-area), always
  through the library's :func:`sfop.geodesic_error`, one memoised
  :class:`sfop.evaluate.Geodesics` per target.
- :func:`stamp`: commit, date, machine and BLAS threads of a run.
- :func:`write_results`: ``benchmarks/results/NAME.json``, which
  ``benchmarks/tables.py`` turns into the tables of README.md and docs/benchmarks.md.

Benchmarks run sfop as a user does: no thread or environment variable is set here.
"""

import datetime
import json
import os
import platform
import subprocess

import numpy as np
from threadpoolctl import threadpool_info

import sfop
from sfop.evaluate import Geodesics

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DATA = os.environ.get("SFOP_DATA", os.path.join(ROOT, "..", "shared", "data"))
RESULTS = os.path.join(HERE, "results")


def require(path):
    """``path`` if it exists, else exit with a one-line message (the data is not shipped)."""
    if not os.path.exists(path):
        raise SystemExit(f"benchmark data not found: {path} (set SFOP_DATA)")
    return path


def commit():
    """The checked-out commit (short hash), with ``+`` when the tree has changes."""

    def git(*args):
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True).stdout.strip()

    head = git("rev-parse", "--short", "HEAD") or "unknown"
    dirty = git("status", "--porcelain", "--untracked-files=no", "--", "sfop", "cli")
    return head + ("+" if dirty else "")


def machine():
    """A one-line description of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    blas = sorted({f"{i['internal_api']} {i['num_threads']} threads" for i in threadpool_info()})
    return f"{os.cpu_count()} cores, {cpu}; {', '.join(blas)}; Python {platform.python_version()}"


def stamp(command):
    """What a results file says of its run: the command, commit, date and machine."""
    return {
        "command": command,
        "commit": commit(),
        "date": datetime.date.today().isoformat(),
        "machine": machine(),
        "sfop": sfop.__version__,
    }


class Errors:
    """Mean geodesic errors (x100, normalised by sqrt(area)) of maps onto a few targets.

    ``keep``: how many targets' geodesics stay memoised (each holds one row of
    distances per ground-truth point); benchmarks visit the pairs target by target.
    """

    def __init__(self, keep=2):
        self.keep = keep
        self._geo = {}

    def geodesics(self, key, V, F):
        if key not in self._geo:
            if len(self._geo) >= self.keep:
                self._geo.pop(next(iter(self._geo)))
            self._geo[key] = Geodesics(V, F, memo=True)
        return self._geo[key]

    def error(self, p2p, key, V, F, gt_a, gt_b):
        """100 x the mean of :func:`sfop.geodesic_error` of ``p2p`` on target ``(V, F)``."""
        geo = self.geodesics(key, V, F)
        return 100 * sfop.geodesic_error(p2p, V, F, gt_a, gt_b, geo=geo).mean


def summary(errors, seconds):
    """Mean, median, share of pairs above 10 and mean seconds of a set of pairs."""
    e, s = np.asarray(errors, dtype=float), np.asarray(seconds, dtype=float)
    return {
        "pairs": int(len(e)),
        "mean": round(float(e.mean()), 3),
        "median": round(float(np.median(e)), 3),
        "over_10": round(float((e > 10).mean()), 4),
        "max": round(float(e.max()), 3),
        "seconds": round(float(s.mean()), 3),
    }


def write_json(name, payload):
    """Write ``results/NAME.json`` atomically; returns its path."""
    os.makedirs(RESULTS, exist_ok=True)
    path = os.path.join(RESULTS, name + ".json")
    with open(path + ".tmp", "w") as fh:
        json.dump(payload, fh, indent=1)
        fh.write("\n")
    os.replace(path + ".tmp", path)
    return path


def write_results(name, meta, groups, pairs):
    """Write ``results/NAME.json``: the stamp ``meta``, ``groups`` (label -> summary) and
    the per-pair records; returns its path."""
    return write_json(name, {"meta": meta, "groups": groups, "pairs": pairs})


GROUPS_HEADER = [
    "| set | pairs | mean | median | pairs > 10 | max | s / pair |",
    "|---|---|---|---|---|---|---|",
]


def group_rows(groups):
    """The markdown rows of ``groups`` (label -> :func:`summary`), under :data:`GROUPS_HEADER`."""
    return [
        f"| {label} | {g['pairs']} | {g['mean']:.2f} | {g['median']:.2f} | {100 * g['over_10']:.1f}% "
        f"| {g['max']:.1f} | {g['seconds']:.2f} |"
        for label, g in groups.items()
    ]


def print_groups(groups):
    """The groups as a markdown table on stdout."""
    print("\n".join(GROUPS_HEADER + group_rows(groups)))


class Table:
    """A benchmark's table: printed row by row as markdown, then written as
    ``results/NAME.json`` (``columns``, ``rows``) for ``benchmarks/tables.py``."""

    def __init__(self, columns):
        self.columns = list(columns)
        self.rows = []
        print("| " + " | ".join(self.columns) + " |")
        print("|" + "---|" * len(self.columns), flush=True)

    def add(self, *cells):
        """One row: its cells as they are printed (strings or numbers)."""
        row = [c if isinstance(c, (int, float, str)) or c is None else str(c) for c in cells]
        self.rows.append(row)
        print("| " + " | ".join("" if c is None else str(c) for c in row) + " |", flush=True)

    def write(self, name, meta):
        path = write_json(name, {"meta": meta, "columns": self.columns, "rows": self.rows})
        print("#", path)
        return path
