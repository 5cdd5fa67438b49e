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
from multiprocessing import connection
import os
import signal
import time

from rsr_ros.apps import progress as progress_mod
from rsr_ros.errors import UsageError

#: How often (s) the parent looks for finished tasks and relayed progress.
POLL_S = 0.5
#: Seconds a cancelled worker has to exit after SIGTERM before it is killed.
CANCEL_GRACE_S = 5.0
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
    return Batch(fn, tasks, n, progress, done).wait()


class Batch:
    """``tasks`` running in ``n`` forked processes, forked here and now; ``wait()`` collects
    the results (in task order), relaying progress, and may run in another thread: the
    forks happen in the thread that made the batch, before it goes on (``rsr demo`` starts
    the comparison, then runs its ROS loop while a thread waits for the comparison)."""

    def __init__(self, fn, tasks, n, progress=None, done=None):
        ctx = multiprocessing.get_context('fork')   # workers share what the parent loaded
        self.reports = ctx.SimpleQueue()             # no feeder thread: safe to fork beside
        self.progress, self.done = progress, done
        self.out = [None] * len(tasks)
        self.pool = ProcessPoolExecutor(n, mp_context=ctx, initializer=progress_mod.install,
                                        initargs=(self.reports.put,))
        try:    # with the fork context the first submit forks every worker
            self.index = {self.pool.submit(fn, task): i for i, task in enumerate(tasks)}
        except BaseException:
            self.pool.shutdown(cancel_futures=True)
            raise

    def _relay(self):
        while not self.reports.empty():
            key, count, sim = self.reports.get()
            if self.progress is not None:
                self.progress.update(count, sim, key)

    def processes(self) -> list:
        """The worker processes (``multiprocessing.Process``), while the pool holds them."""
        return list((getattr(self.pool, '_processes', None) or {}).values())

    def cancel(self) -> None:
        """Stop now: pending tasks are dropped, running workers terminated (the caller
        failed and will not wait; a running task would otherwise hold the exit).  Returns
        once every worker has exited and been reaped."""
        procs = self.processes()
        terminate = getattr(self.pool, 'terminate_workers', None)   # Python 3.14+
        if terminate is not None:
            terminate()
        else:
            for proc in procs:
                proc.terminate()
        # One reaper only: the pool's manager thread joins the dead workers, and we wait for
        # it.  Joining them here too races it for the same pid: the loser's waitpid meets
        # ECHILD, and multiprocessing may then never learn the exit code, so the process
        # stays in active_children() for good (CI, stop 21, second try).  So a worker that
        # outlives SIGTERM is found by its sentinel (which reaps nothing) and killed.
        deadline = time.monotonic() + CANCEL_GRACE_S
        left = {proc.sentinel: proc for proc in procs}
        while left and time.monotonic() < deadline:
            for sentinel in connection.wait(list(left), deadline - time.monotonic()):
                del left[sentinel]
        for proc in left.values():
            try:
                os.kill(proc.pid, signal.SIGKILL)   # not reaped yet: the pid is still its
            except ProcessLookupError:
                pass                                # it exited just now
        self.pool.shutdown(wait=True, cancel_futures=True)

    def wait(self) -> list:
        """The results in task order, once every task is done (a task's error raises)."""
        try:
            pending = set(self.index)
            while pending:
                finished, pending = wait(pending, timeout=POLL_S, return_when=FIRST_COMPLETED)
                self._relay()
                for future in finished:
                    i = self.index[future]
                    self.out[i] = future.result()
                    if self.done:
                        self.done(i, self.out[i])
                if self.progress is not None:
                    self.progress.show()
            self._relay()
        finally:
            self.pool.shutdown(cancel_futures=True)
        return self.out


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
