"""Process pools and logged batch runs (survey, void fits, the diagnosis table, the crash hunt).

numpy's BLAS (OpenBLAS) starts as many threads as there are cores in every
process, so two workers on two cores run four threads that spin against each
other: a whole train's diagnosis (clean hidden-cause seed 300, an ICE 1 of 56
axles) took 309 s in each of two processes side by side, and 65 s with one
BLAS thread each. Every worker of :func:`process_pool` keeps its share of the
cores (threadpoolctl sets the limit inside the running process, which an
environment variable cannot once numpy is loaded).
"""
import json
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

from threadpoolctl import threadpool_limits

_limits = []     # the limit of this worker process, kept for its lifetime


def available_cores():
    """Cores available to this process."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def share_cores(workers):
    """Limit this process, one of ``workers`` side by side, to
    ``available_cores() // workers`` BLAS threads (at least one), for its lifetime."""
    # a spawned worker has not loaded numpy yet: load its BLAS, then limit it
    import numpy  # noqa: F401
    _limits.append(threadpool_limits(limits=max(1, available_cores() // workers)))


def process_pool(workers, *, mp_context=None):
    """A ``ProcessPoolExecutor`` of ``workers`` processes, each keeping its
    share of the cores (:func:`share_cores`)."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=mp_context,
                               initializer=share_cores, initargs=(workers,))


def logged_map(fn, jobs, *, workers, log_path):
    """``fn(*job)`` for each job on ``workers`` processes, in order, each result
    appended to the JSON-lines log ``log_path`` as it arrives (so that a run
    cut short keeps what finished); yields the results."""
    with open(log_path, "a") as log, process_pool(workers) as pool:
        for result in pool.map(fn, *zip(*jobs)):
            log.write(json.dumps(result, default=float) + "\n")
            log.flush()
            yield result


def read_log(path):
    """The results of a JSON-lines log written by :func:`logged_map`."""
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def add_batch_options(ap, *, log_default, summary):
    """``--jobs``, ``--log`` and ``--summarise`` of a batch run (:func:`run_batch`)
    on the ``argparse`` parser ``ap``; ``summary`` names what a summary prints."""
    ap.add_argument("--jobs", type=int, default=1, help="worker processes")
    ap.add_argument("--log", default=log_default, help="JSON line per case (appended)")
    ap.add_argument("--summarise", metavar="LOG", nargs="+",
                    help=f"only print the {summary} of these logs, merged")


def run_batch(args, fn, jobs, *, summarise, describe):
    """A batch run's main: where ``args.summarise`` names logs, print
    ``summarise`` of their results merged; else ``fn(*job)`` for each job on
    ``args.jobs`` processes, logged to ``args.log`` (:func:`logged_map`), a
    progress line (``describe(result)``) on stderr for each, then the summary.

    Returns
    -------
    int
        The exit status, 0.
    """
    if args.summarise:
        missing = [path for path in args.summarise if not os.path.isfile(path)]
        if missing:
            raise SystemExit(f"--summarise: no log at {', '.join(missing)}")
        print(summarise([r for path in args.summarise for r in read_log(path)]))
        return 0
    done = []
    t0 = time.perf_counter()
    for result in logged_map(fn, jobs, workers=args.jobs, log_path=args.log):
        done.append(result)
        print(f"[{len(done)}/{len(jobs)} {time.perf_counter() - t0:.0f} s] {describe(result)}",
              file=sys.stderr)
    print(summarise(done))
    return 0
