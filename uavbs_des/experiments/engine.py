"""The job engine of sweeps and reproductions: executors, Dask, resumable jobs.

:func:`open_executor` opens the engine (this process, a pool of local processes, or a Dask
cluster) and :func:`run_jobs` runs every job not done before on it, writing each outcome at once,
atomically, so that a start after a kill skips what is done. :mod:`uavbs_des.experiments.sweep`
and :mod:`uavbs_des.experiments.reproduce_tasks` are its two users.
"""

from __future__ import annotations

import concurrent.futures as cf
import logging
import os
import signal
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager, suppress
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from uavbs_des import __version__
from uavbs_des.io.results import write_atomic
from uavbs_des.models import kernels
from uavbs_des.models.config import ScenarioError

# --- engines --------------------------------------------------------------------------------


class SyncExecutor(cf.Executor):
    """An executor that runs each call in this process, at once, when it is submitted."""

    def submit(self, fn: Callable, /, *args: Any, **kwargs: Any) -> cf.Future:
        future: cf.Future = cf.Future()
        future.set_running_or_notify_cancel()
        try:
            future.set_result(fn(*args, **kwargs))
        except Exception as e:
            future.set_exception(e)
        return future


def _worker_init(parent_pid: int) -> None:
    """Pool worker set-up: Ctrl-C is the parent's to handle; exit if the parent dies."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(1.0)
        os._exit(1)

    threading.Thread(target=watch, daemon=True).start()


def default_workers() -> int:
    """The CPUs this process may use."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        return os.cpu_count() or 1


#: Seconds between two looks at the engine while runs are in flight (Ctrl-C is seen at once).
TICK_S = 0.25
#: Seconds a Dask client may stay disconnected from its scheduler before the sweep ends.
LOST_AFTER_S = 3.0
#: Evaluated on each Dask worker: a builtin (eval) unpickles on a worker without uavbs-des, and
#: the expression imports the package as a run would.
_VERSION_EXPR = "__import__('uavbs_des').__version__"


class DaskEngine:
    """A Dask client, its executor, and what is known of the cluster.

    Args:
        client: A connected ``distributed.Client``.
        address: The scheduler's address (for messages).
    """

    def __init__(self, client: Any, address: str) -> None:
        self.client, self.address = client, address
        self.executor = client.get_executor(pure=False)
        self._gone_since: float | None = None

    def lost(self) -> str | None:
        """A one-line message once the scheduler has been unreachable for :data:`LOST_AFTER_S`."""
        if self.client.status == "running":
            self._gone_since = None
            return None
        now = time.monotonic()
        if self._gone_since is None:
            self._gone_since = now
        if self.client.status in ("closing", "closed") or now - self._gone_since >= LOST_AFTER_S:
            return (
                f"lost the Dask scheduler at {self.address}: restart it and its workers (dask scheduler, then "
                f"dask worker {self.address} on each machine), then run the same command again to resume"
            )
        return None

    def nthreads(self) -> dict[str, int]:
        """Threads of every worker connected now (none while the scheduler is gone)."""
        return self.client.nthreads() if self.client.status == "running" else {}

    def wait_for_workers(self, say: Callable[[str], None]) -> dict[str, int]:
        """Wait until a worker is connected, saying so once; polls, so Ctrl-C stops it.

        Raises:
            ScenarioError: The scheduler was lost while waiting.
        """
        said = False
        while True:
            workers = self.nthreads()
            if workers:
                return workers
            lost = self.lost()
            if lost:
                raise ScenarioError("--scheduler", None, lost)
            if not said:
                say(f"waiting for workers: none is connected to {self.address} (start one: dask worker {self.address})")
                said = True
            time.sleep(TICK_S)

    def check_versions(self, workers: Sequence[str]) -> None:
        """Refuse workers that lack uavbs-des at this version.

        Raises:
            ScenarioError: One line naming every such worker and what it has.
        """
        got = self.client.run(eval, _VERSION_EXPR, workers=list(workers), on_error="return")
        bad = {w: v for w, v in got.items() if v != __version__}
        if bad:
            has = {w: f"no uavbs-des: {type(v).__name__}" if isinstance(v, Exception) else v for w, v in bad.items()}
            shown = ", ".join(f"{w} ({h})" for w, h in sorted(has.items()))
            fix = "install it there and restart them"
            raise ScenarioError("--scheduler", None, f"workers without uavbs-des {__version__}: {shown}; {fix}")

    def close(self) -> None:
        """Shut the executor and the client, bounded in time, whatever state the cluster is in."""
        for step in (lambda: self.executor.shutdown(wait=False), lambda: self.client.close(timeout=2)):
            with suppress(Exception):  # a lost scheduler: the client is closed already, or cannot say so
                step()


def _say(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


@contextmanager
def open_executor(
    workers: int | None = None, scheduler: str | None = None
) -> Iterator[tuple[cf.Executor, int, Callable[[], str | None]]]:
    """The engine of a sweep, how many runs it executes at once, and a check of its health.

    Args:
        workers: Local processes; 0 or 1 runs in this process; None uses every CPU.
        scheduler: Address of a Dask scheduler (``tcp://HOST:PORT``); needs ``dask.distributed``
            (``pip install 'uavbs-des[cluster]'``) here and uavbs-des at this version on the
            workers. With no worker connected, it says so on stderr and waits for one.

    Yields:
        (executor, capacity in concurrent runs, ``lost()``: None while the engine works, else a
        one-line message of what to restart).

    Raises:
        ScenarioError: ``scheduler`` is given but Dask is missing, the scheduler unreachable,
            or a worker lacks uavbs-des at this version.
    """
    if scheduler is not None:
        try:
            from distributed import Client
        except ImportError:
            raise ScenarioError(
                "--scheduler", None, "needs dask.distributed: pip install 'uavbs-des[cluster]'"
            ) from None
        try:
            client = Client(scheduler, timeout="10s")
        except (OSError, TimeoutError, ValueError) as e:
            raise ScenarioError("--scheduler", None, f"cannot reach {scheduler}: {e}") from None
        engine = DaskEngine(client, scheduler)
        # The client logs a traceback for every failed reconnection, and its event loop (tornado)
        # one for a cancelled future when the scheduler goes away; the sweep says what matters.
        names = ["distributed", "tornado.application"]
        names += [n for n in logging.root.manager.loggerDict if n.startswith("distributed.")]
        levels = {n: logging.getLogger(n).level for n in names}
        for n in names:
            logging.getLogger(n).setLevel(logging.CRITICAL)
        try:
            nthreads = engine.wait_for_workers(_say)
            engine.check_versions(list(nthreads))
            yield engine.executor, max(1, sum(nthreads.values())), engine.lost
        finally:
            engine.close()
            for n, level in levels.items():
                logging.getLogger(n).setLevel(level)
        return
    n = default_workers() if workers is None else workers
    if n <= 1:
        yield SyncExecutor(), 1, _never_lost
        return
    import multiprocessing

    pool = cf.ProcessPoolExecutor(
        max_workers=n,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=_worker_init,
        initargs=(os.getpid(),),
    )
    clean = False
    try:
        yield pool, n, _never_lost
        clean = True
    finally:
        # Interrupted: do not wait for the runs in progress (their results would be dropped).
        procs = [] if clean else list((getattr(pool, "_processes", None) or {}).values())
        pool.shutdown(wait=clean, cancel_futures=True)
        for p in procs:
            p.terminate()


def _never_lost() -> None:
    return None


# --- jobs -----------------------------------------------------------------------------------


@dataclass
class JobReport:
    """What a sweep or a reproduction did.

    Attributes:
        name: The sweep's name.
        total: Runs in the sweep.
        finished: Runs done now, successfully.
        skipped: Runs found done before and not run again.
        failed: Runs that raised (recorded with status ``error``).
        not_run: Runs the engine could not execute (a lost worker, an interruption); not
            recorded, so the next start runs them.
        elapsed_s: Wall time (s).
        results: The ``results.csv`` written.
        errors: (point index, seed, message) of the failed runs.
        lost_runs: (point index, seed, message) of the runs not run, where the engine said why.
        lost: Set when the engine was lost (its scheduler): the one line of what to restart.
    """

    name: str
    total: int
    finished: int = 0
    skipped: int = 0
    failed: int = 0
    not_run: int = 0
    elapsed_s: float = 0.0
    results: Path | None = None
    errors: list[tuple[int, int, str]] = field(default_factory=list)
    lost_runs: list[tuple[int, int, str]] = field(default_factory=list)
    lost: str | None = None

    @property
    def complete(self) -> bool:
        """Whether every run of the sweep is done and succeeded."""
        return self.finished + self.skipped == self.total

    def line(self) -> str:
        """The one-line summary."""
        extra = f", {self.not_run} not run (start the sweep again to resume)" if self.not_run else ""
        return (
            f"sweep {self.name}: {self.total} runs: {self.finished} finished, {self.skipped} skipped, "
            f"{self.failed} failed{extra} in {self.elapsed_s:.1f} s -> {self.results}"
        )


@dataclass(frozen=True)
class Job:
    """One run for :func:`run_jobs`.

    Attributes:
        index: Its number in reports (a sweep's point index, a reproduction's task index).
        seed: Its seed (in reports).
        path: The file its record is written to, atomically, when it ends.
        task: Makes the picklable argument handed to the worker function (made at submission,
            so that only the runs in flight are held).
    """

    index: int
    seed: int
    path: Path
    task: Callable[[], Any]


def _with_kernels(fn: Callable[[Any], dict[str, Any]], task: Any) -> dict[str, Any]:
    """``fn(task)`` in a process that has loaded the compiled association kernel, if numba is
    there: wherever the tasks run (a pool's worker, a Dask worker, this process), its load
    (about 0.5 CPU s) is paid once per process, and from then on the association runs it at
    every size, where it is faster than numpy, with the same bits (docs/PERFORMANCE.md)."""
    kernels.preload()
    return fn(task)


def run_jobs(
    jobs: Sequence[Job],
    executor: cf.Executor,
    fn: Callable[[Any], dict[str, Any]],
    report: JobReport,
    *,
    done_before: Callable[[Job], bool],
    record: Callable[[Job, dict[str, Any]], str],
    window: int,
    make_bar: Callable[[int], Any] | None = None,
    lost: Callable[[], str | None] = _never_lost,
    on_done: Callable[[Job, dict[str, Any]], None] | None = None,
    on_interrupt: Callable[[], Any] | None = None,
) -> JobReport:
    """The engine of sweeps and reproductions: run every job not done before on ``executor``.

    Each job found done (``done_before``) is skipped; the others are submitted as
    ``fn(job.task())``, at most ``window`` at a time. ``fn`` returns ``{"status": "ok", ...}``
    or ``{"status": "error", "error": message, ...}`` and never raises for an error of the run;
    each outcome is written at once, atomically, as ``record(job, outcome)`` to ``job.path``,
    so a start after a kill skips it. A run the engine loses (a dead worker, a lost scheduler)
    is counted as not run and left for the next start.

    Args:
        jobs: The runs, in order (the folders of their paths exist).
        executor: The engine (:func:`open_executor`, or any executor).
        fn: The worker function (module-level, so that it pickles).
        report: Counts go here (``skipped``, ``finished``, ``failed``, ``not_run``, ...).
        done_before: Whether a job's record is there, usable and successful.
        record: The text of a job's record file.
        window: Most runs submitted and not yet collected.
        make_bar: Makes a tqdm-like progress bar (``update(1)``, ``close()``) or None, given
            the count of jobs done before.
        lost: The engine's health check (:func:`open_executor`).
        on_done: Called with each job and its outcome once its record is written.
        on_interrupt: Called on Ctrl-C, after cancelling the runs in flight (e.g. to gather).

    Returns:
        ``report``, filled in.

    Raises:
        KeyboardInterrupt: On Ctrl-C, after ``on_interrupt``.
    """
    todo: deque[Job] = deque()
    for job in jobs:
        if done_before(job):
            report.skipped += 1
        else:
            todo.append(job)
    bar = make_bar(report.skipped) if make_bar is not None else None
    pending: dict[cf.Future, Job] = {}
    broken: str | None = None
    try:
        while todo or pending:
            while todo and broken is None and len(pending) < max(1, window):
                job = todo[0]
                try:
                    future = executor.submit(_with_kernels, fn, job.task())
                except (cf.BrokenExecutor, RuntimeError) as e:
                    broken = f"{type(e).__name__}: {e}"
                    break
                todo.popleft()
                pending[future] = job
            if broken is not None and not pending:
                break
            # Bounded: Ctrl-C is seen, and a lost engine noticed, within a tick.
            done, _ = cf.wait(pending, timeout=TICK_S, return_when=cf.FIRST_COMPLETED)
            for future in done:
                job = pending.pop(future)
                try:
                    outcome = future.result()
                except Exception as e:  # the engine lost the run (CancelledError too): leave it for the next start
                    report.not_run += 1
                    why = f"{type(e).__name__}: {e}" if str(e) else f"{type(e).__name__} (dropped by the engine)"
                    report.lost_runs.append((job.index, job.seed, why))
                else:
                    write_atomic(job.path, record(job, outcome))
                    if outcome["status"] == "ok":
                        report.finished += 1
                    else:
                        report.failed += 1
                        report.errors.append((job.index, job.seed, outcome["error"]))
                    if on_done is not None:
                        on_done(job, outcome)
                if bar is not None:
                    bar.update(1)
            report.lost = lost()
            if report.lost is not None:  # the runs in flight are gone with it, and no new one can start
                report.not_run += len(pending) + len(todo)
                pending.clear()
                todo.clear()
                break
        if broken is not None:
            report.not_run += len(todo)
            report.lost_runs.extend((j.index, j.seed, broken) for j in todo)
    except KeyboardInterrupt:
        for future in pending:
            future.cancel()
        if bar is not None:
            bar.close()
            bar = None
        if on_interrupt is not None:
            on_interrupt()
        raise
    finally:
        if bar is not None:
            bar.close()
    return report
