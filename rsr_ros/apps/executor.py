"""Independent tasks run in local processes (the default) or on a Dask ``distributed``
cluster (``--scheduler ADDRESS``), for ``rsr campaign``, the comparison and the sweeps of
``rsr bench``.

Results come back in task order, whatever order the tasks finish in, so what a caller
sums from them is the same float for float wherever they ran.  A task is a module-level
function and its argument (both pickled to the workers, which must run the same rsr_ros
with the same strategies/ and config/).  Progress: ``done(i, result)`` as each task
finishes; reports from inside a task (:func:`rsr_ros.apps.progress.report`) reach the
given :class:`~rsr_ros.apps.progress.Progress` from local processes (on a cluster only the
finished tasks count).
"""
from __future__ import annotations

from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
import multiprocessing
import os

from rsr_ros.apps import progress as progress_mod
from rsr_ros.errors import UsageError

#: How often (s) the parent looks for finished tasks and relayed progress.
POLL_S = 0.5
#: Seconds to wait for a Dask scheduler to answer before ``--scheduler`` is a usage error.
CONNECT_TIMEOUT_S = 30


@dataclass
class Ran:
    """The tasks' results in task order, and where they ran."""

    results: list
    workers: int            # processes (local) or worker threads (the cluster's)
    where: str              # 'local' or the scheduler's address


def local_workers(jobs: int | None, tasks: int) -> int:
    """Processes for ``tasks`` tasks: ``jobs`` (default one per CPU), at most one per task."""
    return max(1, min(jobs or os.cpu_count() or 1, tasks))


def run(fn, tasks: list, *, jobs: int | None = None, scheduler: str | None = None,
        progress=None, done=None) -> Ran:
    """``[fn(t) for t in tasks]`` in this process (``jobs`` 1), in ``jobs`` forked processes,
    or on the Dask scheduler at ``scheduler``."""
    tasks = list(tasks)
    if scheduler:
        return _on_cluster(fn, tasks, scheduler, progress, done)
    n = local_workers(jobs, len(tasks))
    return Ran(_in_process(fn, tasks, progress, done) if n == 1 else
               _in_processes(fn, tasks, n, progress, done), n, 'local')


def _in_process(fn, tasks, progress, done) -> list:
    saved = progress_mod._sink
    progress_mod.install(progress)
    try:
        out = []
        for i, task in enumerate(tasks):
            out.append(fn(task))
            if done:
                done(i, out[-1])
        return out
    finally:
        progress_mod.install(saved)


def _in_processes(fn, tasks, n, progress, done) -> list:
    ctx = multiprocessing.get_context('fork')   # workers share what the parent loaded
    reports = ctx.SimpleQueue()                  # no feeder thread: safe to fork beside

    def relay():
        while not reports.empty():
            key, count, sim = reports.get()
            if progress is not None:
                progress.update(count, sim, key)

    out = [None] * len(tasks)
    pool = ProcessPoolExecutor(n, mp_context=ctx, initializer=progress_mod.install,
                               initargs=(reports.put,))
    try:
        index = {pool.submit(fn, task): i for i, task in enumerate(tasks)}
        pending = set(index)
        while pending:
            finished, pending = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
            relay()
            for future in finished:
                i = index[future]
                out[i] = future.result()
                if done:
                    done(i, out[i])
            if progress is not None:
                progress.show()
        relay()
    finally:
        pool.shutdown(cancel_futures=True)
    return out


def _on_cluster(fn, tasks, scheduler, progress, done) -> Ran:
    try:        # optional and heavy: only with --scheduler
        from distributed import as_completed, Client
    except ImportError:
        raise UsageError(f'--scheduler {scheduler}: needs the Dask "distributed" package '
                         '(requirements.txt)') from None
    try:
        client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise UsageError(f'--scheduler {scheduler}: cannot connect ({exc})') from None
    try:
        workers = sum(client.nthreads().values())
        futures = client.map(fn, tasks, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        out = [None] * len(tasks)
        try:
            for future in as_completed(futures):
                i = index[future.key]
                out[i] = future.result()
                if done:
                    done(i, out[i])
                if progress is not None:
                    progress.show()
        except BaseException:
            client.cancel(futures)
            raise
        return Ran(out, workers, str(scheduler))
    finally:
        client.close()
