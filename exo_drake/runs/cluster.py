"""Independent tasks (trials, friction chirps, sweep points) on Dask.

:func:`run_tasks` submits ``fn(task)`` per task to a ``LocalCluster`` of
``jobs`` spawned single-thread workers (or ``scheduler=`` an existing one,
docs/sweeps.md) and returns one :class:`TaskResult` each. A task is a plain
picklable dataclass; nothing from pydrake crosses the wire. An exception or
a dead worker fails that task only. Ctrl-C / SIGTERM: tasks not started are
``cancelled``, running ones are interrupted into an orderly stop that
writes the log (:func:`_stop_run`); workers ignore SIGINT. Dask's logs go
to ``<log_dir>/dask*.log``.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses as dc
import logging
import os
import signal
import sys
import threading
import time
import traceback
import uuid
from pathlib import Path
from typing import Any, Callable, Iterator, Sequence

import dask
from distributed import Client, LocalCluster
from distributed.diagnostics.plugin import WorkerPlugin
from distributed.scheduler import KilledWorker
from tqdm import tqdm

from exo_drake.dynamics import aot, kernel_cache
from exo_drake.runs import allocator
from exo_drake.runs.workers import worker_memory_limit
from exo_drake.runs.simulation import SigtermAsInterrupt

DASK_LOG = "dask.log"
# loggers of the main process that Dask writes to (scheduler, nanny, client)
_MAIN_LOGGERS = ("distributed", "tornado", "bokeh", "py.warnings")


@dc.dataclass
class TaskResult:
    """What came back for one task: ``status`` ok (``value`` = what ``fn``
    returned) | error (``error``, ``traceback``) | interrupted (stopped
    outside ``fn``'s own handling) | cancelled (never started)."""

    status: str
    value: Any = None
    error: str | None = None
    traceback: str | None = None


# -- worker side ---------------------------------------------------------------
_LOCK = threading.Lock()
_RUNNING: dict[int, str] = {}   # thread ident -> run id of the task it runs
_STOPPED: set[str] = set()      # run ids told to stop


def _set_async_exc(ident: int, exc) -> None:
    ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(ident),
                                               ctypes.py_object(exc)
                                               if exc else ctypes.c_void_p(0))


def _unregister(ident: int) -> None:
    with _LOCK:
        if _RUNNING.pop(ident, None) is not None:
            _set_async_exc(ident, None)  # drop a stop that came too late


def _call(fn: Callable, task, run_id: str) -> tuple[str, Any]:
    """Run ``fn(task)`` in a worker, stoppable by :func:`_stop_run`."""
    ident = threading.get_ident()
    with _LOCK:
        if run_id in _STOPPED:
            return "cancelled", None
        _RUNNING[ident] = run_id
    try:
        try:
            out = fn(task)
        finally:
            _unregister(ident)
    except KeyboardInterrupt:  # the stop landed outside fn's own handler
        _unregister(ident)
        return "interrupted", None
    return "ok", out


def _stop_run(run_id: str) -> int:
    """(Runs on each worker.) Stop the tasks of ``run_id``; returns how
    many were running."""
    with _LOCK:
        _STOPPED.add(run_id)
        running = [i for i, r in _RUNNING.items() if r == run_id]
        for ident in running:
            _set_async_exc(ident, KeyboardInterrupt)
    return len(running)


def _quiet_known_warning(record) -> bool:
    """Drop Drake's per-trial note that the ground half space takes no part
    in deformable contact (there is none); it would scroll the progress bar."""
    return "half spaces are not currently supported for deformable" \
        not in record.getMessage()


class WorkerSetup(WorkerPlugin):
    """Per worker: Dask's logging to ``<log_dir>/dask-worker-<pid>.log``
    (not the terminal), Drake's known contact note dropped, SIGINT ignored
    (the main process stops the run, see the module doc)."""

    def __init__(self, log_dir: str):
        self.log_dir = log_dir
        self._handler = None

    def setup(self, worker) -> None:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        logging.getLogger("drake").addFilter(_quiet_known_warning)
        log = logging.getLogger("distributed")
        for h in list(log.handlers):
            if isinstance(h, logging.StreamHandler) and not isinstance(
                    h, logging.FileHandler):
                log.removeHandler(h)
        Path(self.log_dir).mkdir(parents=True, exist_ok=True)
        self._handler = logging.FileHandler(
            Path(self.log_dir) / f"dask-worker-{os.getpid()}.log")
        self._handler.setFormatter(logging.Formatter(
            "%(asctime)s %(name)s %(levelname)s %(message)s"))
        log.addHandler(self._handler)
        log.propagate = False

    def teardown(self, worker) -> None:
        if self._handler is not None:
            logging.getLogger("distributed").removeHandler(self._handler)
            self._handler.close()


# -- main side -----------------------------------------------------------------
@contextlib.contextmanager
def captured_logs(path: Path) -> Iterator[None]:
    """Dask's loggers of this process (and Python warnings) to ``path``
    instead of the terminal, restored afterwards."""
    path.parent.mkdir(parents=True, exist_ok=True)
    handler = logging.FileHandler(path)
    handler.setFormatter(logging.Formatter(
        "%(asctime)s %(name)s %(levelname)s %(message)s"))
    saved = []
    for name in _MAIN_LOGGERS:
        lg = logging.getLogger(name)
        saved.append((lg, list(lg.handlers), lg.propagate))
        for h in list(lg.handlers):
            lg.removeHandler(h)
        lg.addHandler(handler)
        lg.propagate = False
    logging.captureWarnings(True)
    try:
        yield
    finally:
        logging.captureWarnings(False)
        for lg, handlers, propagate in saved:
            lg.removeHandler(handler)
            for h in handlers:
                lg.addHandler(h)
            lg.propagate = propagate
        handler.close()


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """SIGINT ignored while the local cluster starts: the worker processes
    it spawns inherit the disposition (an ignored signal stays ignored
    across exec, and Python keeps it so), so a terminal's Ctrl-C, sent to
    the whole process group, reaches only this process. A Ctrl-C during
    those seconds is lost; a worker the nanny restarts later gets the same
    from :class:`WorkerSetup`."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def workers_load_compiled_kernels() -> None:
    """Before a local cluster starts: with ``$EXO_DRAKE_KERNELS`` auto (the
    default), the kernels compiled ahead of time for these sources, once
    (about 2 min; :func:`exo_drake.dynamics.aot.build`), so that every
    worker loads them without numba (≈ 100 MB less per trial process, no
    compilation in any worker; docs/performance.md). ``jit`` (the test
    suite) or ``aot`` leave it as it is. If the module cannot be built (no C
    compiler, a read-only cache folder), a warning, and the workers compile
    with numba as before."""
    if (os.environ.get(kernel_cache.KERNELS_ENV) or "auto") != "auto":
        return
    if not os.path.exists(kernel_cache.aot_path()):
        print("compiling the kernels ahead of time for the workers (once for "
              "these sources, about 2 min) ...", file=sys.stderr, flush=True)
    try:
        aot.build()
    except (OSError, RuntimeError) as e:   # no compiler, a read-only cache
        print("warning: the kernels could not be compiled ahead of time, the "
              f"workers use numba's: {str(e).splitlines()[0]}",
              file=sys.stderr, flush=True)


# A local worker walks in a thread beside its event loop, which takes the
# GIL for every periodic callback: Dask's statistical profiler samples the
# walk's stack every 10 ms, the event loop's own tick runs every 20 ms, the
# memory monitors (nanny and worker) read /proc every 100 ms, the system
# monitor every 500 ms. None of them serves a local run of ours (no
# dashboard); with them this far apart two walks side by side ran ≈ 1.13x
# faster (docs/performance.md, "Quiet workers"). The memory limit is still
# enforced, within 2 s.
QUIET_WORKERS = {
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.worker.memory.monitor-interval": "2s",
    "distributed.admin.system-monitor.interval": "5s",
}


@contextlib.contextmanager
def _environ_kept(keys: tuple[str, ...]) -> Iterator[None]:
    """These variables of this process's environment as they were, once the
    block ends (a nanny writes its workers' ``pre-spawn-environ`` here)."""
    saved = {k: os.environ.get(k) for k in keys}
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def dask_client(*, jobs: int, scheduler: str | None = None,
                log_dir: str | Path) -> Iterator[Client]:
    """A client of ``scheduler`` or of a new :class:`LocalCluster` of
    ``jobs`` processes (closed on exit), with :class:`WorkerSetup` on every
    worker; Dask's logs under ``log_dir``."""
    log_dir = Path(log_dir)
    plugin_name = f"exo-drake-setup-{uuid.uuid4().hex[:8]}"
    with captured_logs(log_dir / DASK_LOG), contextlib.ExitStack() as stack:
        cluster = None
        if scheduler:
            client = Client(scheduler, timeout="30s")
        else:
            workers_load_compiled_kernels()
            # the workers' allocator (runs/allocator.py): set before each
            # worker process is spawned, restarts included, so it stays in
            # this process's environment while the cluster lives
            # (Dask's own, the thread counts and glibc's trim threshold,
            # kept beside it)
            preload = allocator.preload_environ()
            stack.enter_context(_environ_kept(tuple(preload)))
            spawn_env = {**dask.config.get(
                "distributed.nanny.pre-spawn-environ", default={}), **preload}
            with _sigint_ignored(), dask.config.set({
                    # a dead worker fails its task at once (as a crashed
                    # process did), the nanny restarts the worker
                    "distributed.scheduler.allowed-failures": 0,
                    "distributed.worker.daemon": True,
                    "distributed.nanny.pre-spawn-environ": spawn_env,
                    **QUIET_WORKERS}):
                cluster = LocalCluster(
                    n_workers=int(jobs), threads_per_worker=1, processes=True,
                    memory_limit=worker_memory_limit(int(jobs)),
                    host="127.0.0.1", scheduler_port=0,
                    dashboard_address=None, silence_logs=logging.WARNING)
                client = Client(cluster)
        try:
            client.register_plugin(WorkerSetup(str(log_dir)), name=plugin_name)
            yield client
        finally:
            try:
                if scheduler:
                    client.unregister_worker_plugin(plugin_name)
            except Exception:
                pass
            client.close()
            if cluster is not None:
                cluster.close()


def run_tasks(client: Client, tasks: Sequence[Any], fn: Callable[[Any], Any],
              *, key: Callable[[Any], str], progress: bool = True,
              desc: str = "tasks", grace_s: float = 60.0,
              status_of: Callable[[TaskResult], str] | None = None
              ) -> tuple[dict[str, TaskResult], bool]:
    """Run ``fn(task)`` for every task on ``client``. Returns ({key: result}
    for every task, in task order; interrupted). ``status_of`` names a
    result in the progress bar (default: its status)."""
    keys = [key(t) for t in tasks]
    if len(set(keys)) != len(keys):
        raise ValueError("run_tasks: task keys must be unique")
    results: dict[str, TaskResult] = {}
    if not tasks:
        return results, False
    run_id = uuid.uuid4().hex[:12]
    status_of = status_of or (lambda r: r.status)
    bar = tqdm(total=len(tasks), unit="task", disable=not progress, desc=desc,
               dynamic_ncols=True)
    futures: dict[Any, str] = {}
    interrupted = False

    def collect(done) -> None:
        for f in done:
            k = futures[f]
            results[k] = _result_of(f)
            bar.update(1)
            bar.set_postfix_str(f"{k}: {status_of(results[k])}", refresh=True)

    def poll(deadline: float = float("inf")) -> None:
        while len(results) < len(futures) and time.monotonic() < deadline:
            collect([f for f, k in futures.items()
                     if k not in results and f.done()])
            time.sleep(0.1)

    try:
        with SigtermAsInterrupt():
            for t, k in zip(tasks, keys):
                f = client.submit(_call, fn, t, run_id, pure=False,
                                  key=f"{desc}-{k}-{run_id}")
                futures[f] = k
            poll()
    except KeyboardInterrupt:
        interrupted = True
        bar.write("interrupted: stopping the running tasks and cancelling "
                  "the others (Ctrl-C again to stop waiting)")
        try:
            with SigtermAsInterrupt():
                client.run(_stop_run, run_id, on_error="ignore")
                poll(time.monotonic() + grace_s)
        except KeyboardInterrupt:
            pass
    finally:
        bar.close()
    for f, k in futures.items():
        if k not in results:
            results[k] = _result_of(f) if f.done() else TaskResult(
                "cancelled", error="not run")
            if not f.done():
                f.cancel()
    for k in keys:  # never submitted (interrupted while submitting)
        results.setdefault(k, TaskResult("cancelled", error="not run"))
    return {k: results[k] for k in keys}, interrupted


def _result_of(f) -> TaskResult:
    if f.status == "cancelled":
        return TaskResult("cancelled", error="not run")
    exc = f.exception()
    if exc is None:
        status, value = f.result()
        return TaskResult(status, value,
                          error=None if status == "ok" else "stopped")
    msg = ("the worker process died (crash, out of memory or killed)"
           if isinstance(exc, KilledWorker) else f"{type(exc).__name__}: {exc}")
    return TaskResult("error", error=msg, traceback="".join(
        traceback.format_exception(type(exc), exc, exc.__traceback__)))


__all__ = ["TaskResult", "dask_client", "run_tasks", "captured_logs",
           "DASK_LOG"]
