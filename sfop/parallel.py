"""Independent work items in forked processes that share the BLAS threads.

Used for the per-shape preparation (:func:`sfop.shape.prepare_all`): the
eigensolver's sparse solves run on one core, so two shapes prepared at once
take about as long as one. Each process gets ``threads // jobs`` BLAS threads,
so that the cores are shared, not oversubscribed. :func:`fork_map` shares
small tasks of one match (the candidate initial maps) between forked processes.
"""

import logging
import multiprocessing
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool

from threadpoolctl import threadpool_info, threadpool_limits

from .errors import InputError, SpectrumError

log = logging.getLogger("sfop")

_LIMITS = []  # a worker's BLAS limit, kept alive for the worker's life


def blas_threads():
    """The BLAS threads this process may use (``OMP_NUM_THREADS`` and the like, else its cores)."""
    counts = [p["num_threads"] for p in threadpool_info() if p.get("user_api") == "blas"]
    if counts:
        return max(1, min(counts))
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1)


def can_fork():
    """Whether work can go to forked processes here: on Linux (elsewhere forking a
    process that has loaded the system's BLAS is not safe), outside daemonic workers."""
    return (
        sys.platform.startswith("linux")
        and "fork" in multiprocessing.get_all_start_methods()
        and not multiprocessing.current_process().daemon
    )


def jobs_count(jobs, n_items):
    """Processes to use for ``n_items`` items: ``jobs`` (an int >= 1 or "auto") capped
    by the items and, for "auto", by :func:`blas_threads`."""
    if isinstance(jobs, str) and jobs == "auto":
        jobs = blas_threads()
    elif not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise InputError(f"jobs must be 'auto' or an integer >= 1, got {jobs!r}")
    return max(1, min(jobs, n_items))


def _limit(threads):
    _LIMITS.append(threadpool_limits(limits=threads, user_api="blas"))


def parallel_map(fn, items, jobs, what=None):
    """``[fn(x) for x in items]``, up to ``jobs`` at once.

    With two or more jobs the items go to forked worker processes (the first one
    runs here when there are no more items than jobs), each limited to
    ``blas_threads() // jobs`` BLAS threads; ``fn``, the items and the results
    must pickle. An exception raised by ``fn`` is raised here, the first item's
    first; a worker that dies (killed, out of memory) raises
    :class:`sfop.SpectrumError` naming its item (``what[i]``).
    """
    items = list(items)
    jobs = min(int(jobs), len(items))
    if jobs < 2 or not can_fork():
        return [fn(x) for x in items]
    what = what or [f"item {i}" for i in range(len(items))]
    threads = max(1, blas_threads() // jobs)
    here = len(items) <= jobs  # the first item in this process, the others one worker each
    workers = jobs - 1 if here else jobs
    log.debug("%d items in %d processes, %d BLAS thread(s) each", len(items), jobs, threads)
    with ProcessPoolExecutor(
        workers, mp_context=multiprocessing.get_context("fork"), initializer=_limit, initargs=(threads,)
    ) as pool:
        futures = [pool.submit(fn, x) for x in items[1 if here else 0 :]]
        results = []
        if here:
            with threadpool_limits(limits=threads, user_api="blas"):
                results.append(fn(items[0]))
        for i, f in enumerate(futures, start=1 if here else 0):
            try:
                results.append(f.result())
            except BrokenProcessPool:
                raise SpectrumError(
                    f"{what[i]}: the process preparing it ended unexpectedly (out of memory?)"
                ) from None
    import resource  # POSIX, as fork is

    # the largest peak of any process this one has waited for (KB on Linux)
    peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    log.info("%d items in %d processes; peak memory of the largest worker %.0f MB", len(items), jobs, peak)
    return results


def fork_map(fn, items, jobs):
    """``[fn(x) for x in items]``, the items dealt round-robin to ``jobs`` processes.

    For tasks of one match that are too small for a multi-threaded BLAS but
    independent (the candidate initial maps: the k0 = 50 solves are 5 GFlop
    Cholesky factorisations, whose LAPACK wrapper keeps the GIL, so threads would
    run them one at a time). Item i goes to process i % jobs; this process
    computes its share while ``jobs - 1`` forked ones compute theirs, so ``fn``
    and the items need not pickle (the children inherit them), only the results.
    The caller sets the BLAS threads (one per process). Serial where
    processes cannot be forked (:func:`can_fork`) or for one job. A child that
    fails raises its exception here; one that dies (killed, out of memory) has
    its share computed here, with a warning.
    """
    items = list(items)
    jobs = min(int(jobs), len(items))
    if jobs < 2 or not can_fork():
        return [fn(x) for x in items]
    ctx = multiprocessing.get_context("fork")
    children = []
    for j in range(1, jobs):
        recv, send = ctx.Pipe(duplex=False)
        proc = ctx.Process(target=_fork_child, args=(fn, items[j::jobs], send), daemon=True)
        proc.start()
        send.close()
        children.append((j, proc, recv))
    out, errors = [None] * len(items), []
    try:
        out[0::jobs] = [fn(x) for x in items[0::jobs]]
    finally:  # the children are waited for in any case
        for j, proc, recv in children:
            try:
                status, value = recv.recv()
            except EOFError:
                status, value = "died", None
            finally:
                recv.close()
                proc.join()
            if status == "died":
                log.warning(
                    "a worker process ended unexpectedly (out of memory?); its %d tasks run here",
                    len(items[j::jobs]),
                )
                status, value = "ok", [fn(x) for x in items[j::jobs]]
            if status == "ok":
                out[j::jobs] = value
            else:
                errors.append(value)
    if errors:
        raise errors[0]
    return out


def _fork_child(fn, items, send):
    try:
        msg = ("ok", [fn(x) for x in items])
    except BaseException as exc:  # sent to the parent, raised there
        msg = ("error", exc)
    try:
        send.send(msg)
    except Exception as exc:  # an exception or result that does not pickle
        send.send(("error", RuntimeError(f"worker process: {msg[1]!r} ({exc})")))
    send.close()


def share_small(fn, items, processes=None):
    """``[fn(x) for x in items]`` for tasks of one match made of small dense products,
    each on one BLAS thread, shared between as many processes as BLAS threads were
    allowed here (:func:`blas_threads`; :func:`fork_map`). On products this small a
    second BLAS thread costs more than it gains (FAUST_r 081 -> 097, the 8 candidate
    initial maps of :func:`sfop.init.rank_initial_maps`: 0.56 s on one thread, 1.05-1.2 s
    on two), while two processes share them (0.48-0.51 s). ``processes``: at most this
    many (1: all here). The results are those of one BLAS thread, whatever the processes.
    """
    processes = blas_threads() if processes is None else min(processes, blas_threads())
    with threadpool_limits(limits=1, user_api="blas"):
        return fork_map(fn, items, processes)
