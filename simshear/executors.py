"""Executors: where the independent runs of a sweep or a study are computed.

`execute(fn, tasks, spec)` calls `fn(*args)` for every `(key, args)` task and returns `{key: Outcome}`.
`fn` must be a module-level function (it is pickled to other processes) that writes its own results
(a run file) and returns something small. The executors differ only in where `fn` runs:

- `Local(jobs=1)`: in this process, one task after the other;
- `Local(jobs=N)`, N > 1: N worker processes (spawned, so each loads numba's cache itself), each
  running one task at a time; a worker that dies (SIGKILL, out of memory) loses only its task, which is
  reported as `lost` with the signal, and is replaced;
- `Dask(address)`: tasks submitted to a dask.distributed scheduler (`address` "local" starts a
  LocalCluster of `jobs` single-threaded worker processes); needs the `dask` extra
  (`pip install 'simshear[dask]'`). A worker that dies loses its task (dask may retry it elsewhere).

SIGINT and SIGTERM stop every executor the same way: no new task starts, running tasks are sent
SIGTERM (runs checkpoint and mark their files interrupted; a Dask cluster is closed, leaving its runs
to be resumed) and `Interrupted` is raised (exit 130). `on_event(kind, key, detail)` reports `start`,
`done`, `lost` and `error` for a progress display.
"""

from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection as mpc
import os
import pickle
import signal
import sys
import threading
import time as wallclock
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rich.progress import BarColumn, MofNCompleteColumn, TextColumn, TimeElapsedColumn, TimeRemainingColumn
from rich.progress import Progress as RichProgress

from simshear.errors import ConfigError, Interrupted
from simshear.signals import StopSignals

EventFn = Callable[[str, str, Any], None]
#: bound on worker processes: more than this on one machine is a typo, not a plan
MAX_JOBS = 512


@dataclass(frozen=True)
class Local:
    """Worker processes on this machine (1: in this process)."""

    jobs: int = 1


@dataclass(frozen=True)
class Dask:
    """A dask.distributed scheduler at `address` ("local": a LocalCluster of `jobs` workers)."""

    address: str
    jobs: int = 2


@dataclass
class Outcome:
    """What became of one task: `ok` (with `value`), `error` (an exception `fn` raised: `message`) or
    `lost` (its worker process died: `message` says how)."""

    status: str
    value: Any = None
    message: str = ""


def default_jobs() -> int:
    """The cores this process may use."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def check_jobs(jobs: int) -> int:
    if not 1 <= int(jobs) <= MAX_JOBS:
        raise ConfigError(f"-j {jobs}: the number of worker processes must be from 1 to {MAX_JOBS}")
    return int(jobs)


def _noop(kind: str, key: str, detail: Any) -> None:  # noqa: ARG001
    return None


def execute(
    fn: Callable[..., Any],
    tasks: list[tuple[str, tuple]],
    spec: Local | Dask,
    on_event: EventFn | None = None,
) -> dict[str, Outcome]:
    """Run `fn(*args)` for every task with the executor `spec`; see the module docstring."""
    on_event = on_event or _noop
    if isinstance(spec, Dask):
        return _dask(fn, tasks, spec, on_event)
    if check_jobs(spec.jobs) == 1 or len(tasks) <= 1:
        return _serial(fn, tasks, on_event)
    return _pool(fn, tasks, min(spec.jobs, len(tasks)), on_event)


# ---------------------------------------------------------------------------------------------
# In this process


def _serial(fn, tasks, on_event) -> dict[str, Outcome]:
    out: dict[str, Outcome] = {}
    with StopSignals() as stop:
        for key, args in tasks:
            if stop.signal:
                break
            on_event("start", key, os.getpid())
            try:
                # a run installs its own SIGINT/SIGTERM handlers for its duration and raises
                # Interrupted after checkpointing; between runs the flag above catches the signal
                value = fn(*args)
            except Interrupted:
                raise
            except Exception as exc:  # noqa: BLE001 - reported per task, the others go on
                out[key] = Outcome("error", message=_one_line(exc))
                on_event("error", key, out[key].message)
                continue
            out[key] = Outcome("ok", value)
            on_event("done", key, value)
        if stop.signal:
            raise Interrupted(f"interrupted by {stop.signal}; finished runs are kept, rerun to do the rest")
    return out


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text


# ---------------------------------------------------------------------------------------------
# Worker processes


#: how often a worker looks whether its sweep's process still lives [s]
ORPHAN_CHECK_S = 0.5


def _stop_when_orphaned(period: float = ORPHAN_CHECK_S) -> None:
    """A worker whose parent died (SIGKILL of the sweep) sends itself SIGTERM: its run checkpoints and
    marks its file interrupted within a couple of seconds, instead of running on unseen (a rerun would
    meet its lock); a daemon thread, since the main thread is inside the run. (Its reports then find the
    pipe closed, `_report`, which ends the worker.)"""
    parent = mp.parent_process()
    if parent is None:
        return

    def watch() -> None:
        while parent.is_alive():
            wallclock.sleep(period)
        os.kill(os.getpid(), signal.SIGTERM)

    threading.Thread(target=watch, name="simshear-orphan-watch", daemon=True).start()


def _worker(tasks_in, results_out) -> None:
    """A worker process: run tasks until told to stop (None); report start, result or error on its own
    pipe (results_out, a write-only Connection: see `_pool`)."""
    # the parent decides what a Ctrl-C means (it forwards SIGTERM to busy workers); a run in progress
    # installs its own handlers, which checkpoint and stop it
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _stop_when_orphaned()
    while True:
        item = tasks_in.get()
        if item is None:
            return
        key, fn, args = item
        if not _report(results_out, (key, "start", os.getpid())):
            return
        try:
            value = fn(*args)
        except Interrupted as exc:
            _report(results_out, (key, "interrupted", _one_line(exc)))
            return
        except Exception as exc:  # noqa: BLE001
            report = (key, "error", _one_line(exc))
        else:
            report = (key, "done", value)
        if not _report(results_out, report):
            return


def _report(results_out, msg) -> bool:
    """Send a report to the parent; False if its end of the pipe is gone (the sweep died: the worker then
    ends quietly, its run already checkpointed, rather than with a traceback)."""
    try:
        results_out.send(msg)
    except OSError:  # BrokenPipeError: nobody reads any more
        return False
    return True


@dataclass
class _Slot:
    proc: Any
    inbox: Any
    conn: Any  # the read end of the worker's own result pipe (None once it is closed)
    key: str | None = None  # the task it is running


def _receive(slot: _Slot, handle) -> None:
    """Handle one report waiting on the slot's pipe; a pipe that ends, or a report cut short (the
    worker was killed while it wrote), closes it: the worker is gone, and its task is reported lost."""
    try:
        msg = slot.conn.recv()
    except (EOFError, OSError, pickle.UnpicklingError, ValueError):
        slot.conn.close()
        slot.conn = None
        return
    handle(*msg)


def _poll(slots, handle, timeout: float) -> None:
    """Wait up to `timeout` s for reports on the workers' pipes and handle every one that came."""
    conns = {s.conn: s for s in slots if s.conn is not None}
    if not conns:
        wallclock.sleep(timeout)
        return
    for c in mpc.wait(list(conns), timeout=timeout):
        _receive(conns[c], handle)


def _pool(fn, tasks, jobs: int, on_event) -> dict[str, Outcome]:
    """N worker processes. Each has its own task queue and its own result pipe: a worker killed while it
    reports (SIGKILL, out of memory) can leave a shared queue's lock taken and its stream cut, after
    which no other worker's report would arrive (seen: a sweep that hung after SIGKILL of both
    workers); with a pipe per worker only the killed one's pipe is lost, and it is discarded with it."""
    ctx = mp.get_context("spawn")  # no forked numba or HDF5 state: each worker starts clean
    pending = list(tasks)
    out: dict[str, Outcome] = {}
    slots: list[_Slot] = []

    def spawn() -> _Slot:
        inbox = ctx.Queue()
        r, w = ctx.Pipe(duplex=False)
        p = ctx.Process(target=_worker, args=(inbox, w), daemon=True)
        p.start()
        w.close()  # the worker's end: the read end sees EOF when the worker is gone
        return _Slot(p, inbox, r)

    def handle(key, kind, detail) -> None:
        slot = next((s for s in slots if s.key == key), None)
        if kind == "start":
            on_event("start", key, detail)
            return
        if slot is not None:
            slot.key = None
        if kind == "done":
            out[key] = Outcome("ok", detail)
            on_event("done", key, detail)
        elif kind == "error":
            out[key] = Outcome("error", message=detail)
            on_event("error", key, detail)
        elif kind == "interrupted":
            out[key] = Outcome("error", message=detail)
            if slot is not None:
                slot.proc.join(5)

    with StopSignals() as stop:
        try:
            slots = [spawn() for _ in range(jobs)]
            while pending or any(s.key for s in slots):
                if stop.signal:
                    break
                for s in slots:
                    if s.key is None and pending and s.proc.is_alive():
                        key, args = pending.pop(0)
                        s.key = key
                        s.inbox.put((key, fn, args))
                _poll(slots, handle, 0.2)
                for i, s in enumerate(slots):
                    if not s.proc.is_alive():
                        _drain(s, handle)
                        if s.key is not None:  # it died with a task: only that task is lost
                            code = s.proc.exitcode
                            how = (
                                f"killed by {signal.Signals(-code).name}"
                                if code and code < 0
                                else f"exit {code}"
                            )
                            out[s.key] = Outcome("lost", message=f"worker process {s.proc.pid} {how}")
                            on_event("lost", s.key, out[s.key].message)
                            s.key = None
                        if s.conn is not None:
                            s.conn.close()
                            s.conn = None
                        if pending:
                            slots[i] = spawn()
            if stop.signal:
                _stop_workers(slots, handle)
                raise Interrupted(
                    f"interrupted by {stop.signal}; finished runs are kept, rerun to do the rest"
                )
        finally:
            for s in slots:
                if s.proc.is_alive():
                    s.inbox.put(None)
            for s in slots:
                s.proc.join(10)
                if s.proc.is_alive():
                    s.proc.kill()
                    s.proc.join()
                if s.conn is not None:
                    s.conn.close()
    return out


def _drain(slot: _Slot, handle) -> None:
    """Every report left on the slot's pipe (its worker has ended)."""
    while slot.conn is not None and slot.conn.poll():
        _receive(slot, handle)


def _stop_workers(slots, handle, timeout: float = 60.0) -> None:
    """SIGTERM to the busy workers (their runs checkpoint and stop), then wait for their reports."""
    for s in slots:
        if s.key is not None and s.proc.is_alive():
            os.kill(s.proc.pid, signal.SIGTERM)
    t_end = wallclock.monotonic() + timeout
    while any(s.key and s.proc.is_alive() for s in slots) and wallclock.monotonic() < t_end:
        _poll(slots, handle, 0.2)
    for s in slots:
        _drain(s, handle)


# ---------------------------------------------------------------------------------------------
# Dask


def _dask(fn, tasks, spec: Dask, on_event) -> dict[str, Outcome]:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise ConfigError(
            "--dask needs dask.distributed, which is not installed; install the extra: make install (from a clone), or pip install 'simshear[dask]'"
        ) from None
    out: dict[str, Outcome] = {}
    cluster = None
    with StopSignals() as stop:
        if spec.address == "local":
            cluster = LocalCluster(
                n_workers=check_jobs(spec.jobs),
                threads_per_worker=1,  # one run per worker process, one numba thread per run
                processes=True,
                dashboard_address=None,
            )
            client = Client(cluster)
        else:
            try:
                client = Client(spec.address, timeout=30)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ConfigError(
                    f"--dask {spec.address}: cannot connect to a scheduler there ({exc})"
                ) from None
        try:
            futures = {}
            for key, args in tasks:
                f = client.submit(fn, *args, key=f"simshear-{key}", pure=False)
                futures[f] = key
                on_event("start", key, None)
            ac = as_completed(futures)
            for f in ac:
                key = futures[f]
                try:
                    value = f.result()
                except Exception as exc:  # noqa: BLE001 - a run's error or a worker that died
                    kind = "lost" if type(exc).__name__ == "KilledWorker" else "error"
                    out[key] = Outcome(kind, message=_one_line(exc))
                    on_event(kind, key, out[key].message)
                else:
                    out[key] = Outcome("ok", value)
                    on_event("done", key, value)
                if stop.signal:
                    break
            if stop.signal:
                for f in futures:
                    f.cancel()
                raise Interrupted(
                    f"interrupted by {stop.signal}; finished runs are kept, rerun to do the rest"
                )
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    return out


# ---------------------------------------------------------------------------------------------
# Progress


class Progress:
    """One rich progress display for a whole sweep or study: runs done of the total, running, failed,
    time left (from the mean time per finished run). Shown on a terminal only; elsewhere, and with
    `lines`, one line per finished run on stderr. Use as `on_event` of `execute`."""

    def __init__(self, total: int, what: str = "sweep", enabled: bool = True, lines: bool = False):
        self.total = total
        self.what = what
        self.live = enabled and sys.stderr.isatty()
        self.lines = enabled and (lines or not self.live)
        self.done = self.failed = 0
        self.running: set[str] = set()
        self.bar = None
        self.task = None

    def __enter__(self):
        if self.live:
            self.bar = RichProgress(
                TextColumn(self.what),
                BarColumn(),
                MofNCompleteColumn(),
                TextColumn("running {task.fields[running]}, failed {task.fields[failed]}"),
                TimeElapsedColumn(),
                TextColumn("left"),
                TimeRemainingColumn(),
                transient=False,
            )
            self.bar.__enter__()
            self.task = self.bar.add_task(self.what, total=self.total, running=0, failed=0)
        return self

    def __exit__(self, *exc):
        if self.bar is not None:
            self.bar.__exit__(*exc)
        return False

    def __call__(self, kind: str, key: str, detail: Any) -> None:
        if kind == "start":
            self.running.add(key)
        else:
            self.running.discard(key)
            self.done += 1
            bad = kind in ("lost", "error") or (
                isinstance(detail, dict) and detail.get("status") != "complete"
            )
            self.failed += bool(bad)
            what = detail.get("status") if isinstance(detail, dict) else kind
            if isinstance(detail, dict) and detail.get("resumed"):
                what += " (resumed from its checkpoint)"
            msg = detail.get("message", "") if isinstance(detail, dict) else str(detail or "")
            text = f"{self.what}: {key}: {what}{': ' + msg if msg and bad else ''} ({self.done}/{self.total})"
            if self.lines:
                print(text, file=sys.stderr)
            elif bad and self.bar is not None:  # failures stay on the screen above the bar
                self.bar.console.print(text, markup=False, highlight=False)
        if self.bar is not None:
            self.bar.update(self.task, completed=self.done, running=len(self.running), failed=self.failed)
